#pragma once
// Pictures of the corruption benchmark (train/apply/robustness.h): a heat map of relative robustness
// (models x corruptions) and a contact sheet of what each corruption does to one frame.
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "data/lidar_images.h"

namespace roadfuse::eval {

// Rows: the report's models; columns: its corruptions and "mean". Each cell is coloured by the
// relative robustness in `view` ("perspective" or "bev"; red at 50 % or less, green at 100 %)
// and labelled with it in %; grey "n/a" where the corruption does not apply. CV_8UC3 BGR.
cv::Mat robustness_heatmap(const nlohmann::json& report, const std::string& view);

// Rows: corruptions; columns: the clean frame, then each severity. Each cell shows the
// corrupted camera image above its ADI (after the normal LiDAR pipeline). CV_8UC3 BGR.
cv::Mat corruption_contact_sheet(const std::string& root, const std::string& frame_id,
                                 const data::LidarImageOptions& lidar,
                                 const std::vector<std::string>& corruptions,
                                 const std::vector<int>& severities, uint64_t seed);

}  // namespace roadfuse::eval
