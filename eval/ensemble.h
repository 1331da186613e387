#pragma once
// Merging the road confidence maps of several models into one (`roadfuse ensemble`, `predict`
// with several checkpoints).
//
// Members are 8-bit probability maps of one size (the devkit's PNG bytes: probability b/255),
// so a merge reads the same values whether the members were just computed or read back from
// their PNGs. The methods, for members p_1..p_n (p_i = b_i/255) with byte thresholds k_i (each
// member's MaxF operating point: road where b_i >= k_i, as the devkit counts):
// - mean:       (1/n) sum p_i
// - weighted:   sum w_i p_i / sum w_i (w_i > 0; by default each member's validation MaxF)
// - max:        max_i p_i
// - logit_mean: sigmoid((1/n) sum logit(p_i)), p_i clamped to [0.25/255, 1 - 0.25/255] so that
//               0 and 255 stay finite and one member comes back to its own bytes
// - vote:       (1/n) #{i : b_i >= k_i}, the share of members calling the pixel road
// - confidence: the multi-source merging of the seed paper. With the binary maps B_i = [b_i >= k_i],
//               the intersection zone A = AND_i B_i and the non-intersection zone
//               X = OR_i B_i AND NOT A (the XOR for two members):
//                 C = min(1, box_k(A) + L_C X),  L_C = ceil(k/2)/k - alpha,
//               box_k the k x k mean filter (kernel_size k, odd; border replicated, so a road
//               touching the image edge stays 1 there). The paper's indices of a map C are
//                 I1 = sum C / sum ceil(C)  (mean confidence over the support, C > 0)
//                 I2 = sum floor(C) / sum ceil(C)  (share of the support at full confidence).
// Of one member, mean, weighted, max and logit_mean give back that member's bytes and vote its
// binary map at its threshold; of identical members the same (confidence: the box-filtered
// binary map).
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace roadfuse::eval {

enum class MergeMethod { Mean, Weighted, Max, LogitMean, Vote, Confidence };

// "mean", "weighted", "max", "logit_mean", "vote", "confidence" (the enum's order).
const std::vector<std::string>& merge_method_names();
std::string merge_method_name(MergeMethod method);
// Throws naming `what` (e.g. "--method") and listing the valid names.
MergeMethod parse_merge_method(const std::string& name, const std::string& what);
// Whether the method reads the members' thresholds (vote, confidence).
bool merge_uses_thresholds(MergeMethod method);

struct MergeOptions {
  MergeMethod method = MergeMethod::Mean;
  std::vector<double> weights;  // weighted: one per member, each > 0 and finite
  std::vector<int> thresholds;  // vote, confidence: one byte k_i in 0..255 per member
  int kernel_size = 5;          // confidence: odd, 1..255
  double alpha = 0.1;           // confidence: 0 <= alpha <= ceil(k/2)/k
};

// Throws naming the field when an option does not fit `members` members.
void check_merge_options(const MergeOptions& options, std::size_t members);

// L_C = ceil(k/2)/k - alpha.
double confidence_level(int kernel_size, double alpha);

// Merges CV_8U maps of one size into a CV_32F map in [0, 1]. `what` names the frame in errors.
cv::Mat merge_maps(const std::vector<cv::Mat>& members, const MergeOptions& options,
                   const std::string& what);

struct ConfidenceIndices {
  double i1 = 0, i2 = 0;  // 0 when the support is empty
  int64_t support = 0;    // pixels with C > 0
  int64_t full = 0;       // pixels with C >= 1
};
// I1 and I2 of a CV_32F map in [0, 1].
ConfidenceIndices confidence_indices(const cv::Mat& confidence);

}  // namespace roadfuse::eval
