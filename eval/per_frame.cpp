#include "eval/per_frame.h"

#include <cstdio>
#include <map>
#include <sstream>
#include <stdexcept>

#include "eval/format.h"
#include "nn/atomic_file.h"

namespace roadfuse::eval {

namespace {

std::string fixed(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

void check_threshold(int k, const char* what) {
  if (k < 0 || k >= kThresholdCount)
    throw std::invalid_argument(std::string("per-frame scores: ") + what + " threshold byte " +
                                std::to_string(k) + " is outside 0..255");
}

nlohmann::json histogram_json(const RoadHistogram& h) {
  return {{"road", h.road}, {"non_road", h.non_road}};
}

void read_counts(const nlohmann::json& j, const char* key, std::array<int64_t, kThresholdCount>& out,
                 const std::string& what) {
  if (!j.is_object() || !j.contains(key)) throw std::runtime_error(what + ": missing field '" + key + "'");
  const nlohmann::json& a = j.at(key);
  if (!a.is_array() || a.size() != kThresholdCount)
    throw std::runtime_error(what + "." + key + ": expected an array of " + std::to_string(kThresholdCount) +
                             " counts");
  for (std::size_t b = 0; b < a.size(); ++b) {
    if (!a[b].is_number_integer() || a[b].get<int64_t>() < 0)
      throw std::runtime_error(what + "." + key + "[" + std::to_string(b) + "]: expected a count >= 0");
    out[b] = a[b].get<int64_t>();
  }
}

RoadHistogram histogram_from_json(const nlohmann::json& j, const std::string& what) {
  RoadHistogram h;
  read_counts(j, "road", h.road, what);
  read_counts(j, "non_road", h.non_road, what);
  return h;
}

}  // namespace

FrameScore frame_score(const RoadHistogram& histogram, int threshold_byte) {
  check_threshold(threshold_byte, "the");
  FrameScore s;
  for (int b = threshold_byte; b < kThresholdCount; ++b) {
    s.tp += histogram.road[b];
    s.fp += histogram.non_road[b];
  }
  s.positives = histogram.positives();
  s.fn = s.positives - s.tp;
  const double tp = static_cast<double>(s.tp);
  s.precision = s.tp + s.fp > 0 ? tp / static_cast<double>(s.tp + s.fp) : 0.0;
  s.recall = s.positives > 0 ? tp / static_cast<double>(s.positives) : 0.0;
  s.f1 = s.precision + s.recall > 0 ? 2 * s.precision * s.recall / (s.precision + s.recall) : 0.0;
  return s;
}

std::string per_frame_csv(const std::vector<FrameCounts>& frames, int perspective_threshold_byte,
                          std::optional<int> bev_threshold_byte) {
  check_threshold(perspective_threshold_byte, "the perspective");
  if (bev_threshold_byte) check_threshold(*bev_threshold_byte, "the BEV");
  std::ostringstream csv;
  csv << "frame,category,view,threshold,tp,fp,fn,positives,f1_pct,precision_pct,recall_pct\n";
  auto row = [&](const FrameCounts& f, const char* view, const RoadHistogram& h, int k) {
    const FrameScore s = frame_score(h, k);
    csv << csv_field(f.frame) << "," << csv_field(f.category) << "," << view << ","
        << fixed(k / 255.0, 4) << "," << s.tp << "," << s.fp << "," << s.fn << "," << s.positives << ","
        << fixed(s.f1 * 100, 6) << "," << fixed(s.precision * 100, 6) << "," << fixed(s.recall * 100, 6)
        << "\n";
  };
  for (const FrameCounts& f : frames) row(f, "perspective", f.perspective, perspective_threshold_byte);
  for (const FrameCounts& f : frames) {
    if (!f.bev) continue;
    if (!bev_threshold_byte)
      throw std::invalid_argument("per-frame scores: frame " + f.frame + " has BEV counts but no BEV threshold was given");
    row(f, "bev", *f.bev, *bev_threshold_byte);
  }
  return csv.str();
}

void write_per_frame_csv(const std::string& path, const std::vector<FrameCounts>& frames,
                         int perspective_threshold_byte, std::optional<int> bev_threshold_byte) {
  nn::write_file_atomic(path, per_frame_csv(frames, perspective_threshold_byte, bev_threshold_byte));
}

nlohmann::json frame_counts_to_json(const std::vector<FrameCounts>& frames) {
  nlohmann::json j;
  j["format"] = "roadfuse per-frame counts";
  j["version"] = 1;
  j["thresholds"] = kThresholdCount;
  j["frames"] = nlohmann::json::array();
  for (const FrameCounts& f : frames) {
    nlohmann::json jf = {{"frame", f.frame}, {"category", f.category}, {"perspective", histogram_json(f.perspective)}};
    if (f.bev) jf["bev"] = histogram_json(*f.bev);
    j["frames"].push_back(std::move(jf));
  }
  return j;
}

std::vector<FrameCounts> frame_counts_from_json(const nlohmann::json& j, const std::string& what) {
  if (!j.is_object() || j.value("format", std::string()) != "roadfuse per-frame counts")
    throw std::runtime_error(what + ": field 'format' is not \"roadfuse per-frame counts\"");
  if (!j.contains("version") || j.at("version") != 1)
    throw std::runtime_error(what + ": field 'version': expected 1");
  if (!j.contains("thresholds") || j.at("thresholds") != kThresholdCount)
    throw std::runtime_error(what + ": field 'thresholds': expected " + std::to_string(kThresholdCount));
  if (!j.contains("frames") || !j.at("frames").is_array())
    throw std::runtime_error(what + ": field 'frames': expected an array");
  std::vector<FrameCounts> frames;
  for (std::size_t i = 0; i < j.at("frames").size(); ++i) {
    const nlohmann::json& jf = j.at("frames")[i];
    const std::string where = what + ": frames[" + std::to_string(i) + "]";
    FrameCounts f;
    if (!jf.is_object() || !jf.contains("frame") || !jf.at("frame").is_string())
      throw std::runtime_error(where + ": field 'frame': expected a string");
    if (!jf.contains("category") || !jf.at("category").is_string())
      throw std::runtime_error(where + ": field 'category': expected a string");
    f.frame = jf.at("frame").get<std::string>();
    f.category = jf.at("category").get<std::string>();
    if (!jf.contains("perspective")) throw std::runtime_error(where + ": missing field 'perspective'");
    f.perspective = histogram_from_json(jf.at("perspective"), where + ".perspective");
    if (jf.contains("bev")) f.bev = histogram_from_json(jf.at("bev"), where + ".bev");
    frames.push_back(std::move(f));
  }
  return frames;
}

void write_frame_counts(const std::string& path, const std::vector<FrameCounts>& frames) {
  nn::write_file_atomic(path, frame_counts_to_json(frames).dump() + "\n");
}

std::vector<FrameCounts> read_frame_counts(const std::string& path) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(nn::read_file(path));
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
  return frame_counts_from_json(j, path);
}

std::vector<FrameHistogram> view_frames(const std::vector<FrameCounts>& frames, const std::string& view) {
  if (view != "perspective" && view != "bev")
    throw std::invalid_argument("view_frames: unknown view '" + view + "' (expected perspective or bev)");
  std::vector<FrameHistogram> out;
  for (const FrameCounts& f : frames) {
    if (view == "perspective") out.push_back({f.frame, f.category, f.perspective});
    else if (f.bev) out.push_back({f.frame, f.category, *f.bev});
  }
  return out;
}

std::vector<FrameHistogram> sum_over_folds(const std::vector<std::vector<FrameHistogram>>& folds,
                                           const std::string& what) {
  std::map<std::string, FrameHistogram> sum;
  std::map<std::string, std::pair<int64_t, int64_t>> truth;  // fold 0's positives, negatives
  for (std::size_t k = 0; k < folds.size(); ++k) {
    std::map<std::string, const FrameHistogram*> fold;
    for (const FrameHistogram& f : folds[k])
      if (!fold.emplace(f.frame, &f).second)
        throw std::invalid_argument(what + ": fold " + std::to_string(k) + " lists frame '" + f.frame + "' twice");
    if (k == 0) {
      for (const auto& [id, f] : fold) {
        sum[id] = *f;
        truth[id] = {f->histogram.positives(), f->histogram.negatives()};
      }
      continue;
    }
    if (fold.size() != sum.size())
      throw std::invalid_argument(what + ": fold " + std::to_string(k) + " has " + std::to_string(fold.size()) +
                                  " test frames, the first fold " + std::to_string(sum.size()));
    for (const auto& [id, f] : fold) {
      auto it = sum.find(id);
      if (it == sum.end())
        throw std::invalid_argument(what + ": fold " + std::to_string(k) + " has test frame '" + id +
                                    "', which the first fold has not");
      if (truth[id] != std::make_pair(f->histogram.positives(), f->histogram.negatives()))
        throw std::invalid_argument(what + ": fold " + std::to_string(k) + " scored test frame '" + id +
                                    "' against another ground truth than the first fold");
      it->second.histogram += f->histogram;
    }
  }
  std::vector<FrameHistogram> out;
  for (auto& [id, f] : sum) out.push_back(std::move(f));
  return out;
}

}  // namespace roadfuse::eval
