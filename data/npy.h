#pragma once
// NumPy .npy v1.0 files for 2-D CV_32F ('<f4') and CV_8U ('|u1') matrices in C order, so the
// LiDAR images can be checked in Python with np.load.
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace roadfuse::data {

// Atomic (nn::write_file_atomic). Other types or channel counts are errors naming the path.
void write_npy(const std::string& path, const cv::Mat& mat);

// An N-D '<f4' array of `shape` (C order) from `values`, e.g. a [N, C, H, W] tensor. Atomic.
void write_npy(const std::string& path, const std::vector<int64_t>& shape, const float* values);

// Reads what write_npy writes for a matrix ('<f4' or '|u1', 2-D, fortran_order False); else an error.
cv::Mat read_npy(const std::string& path);

}  // namespace roadfuse::data
