#include "data/splits.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <stdexcept>

#include "data/hash.h"
#include "nn/atomic_file.h"
#include "nn/rng.h"

namespace roadfuse::data {

namespace {

using ByCategory = std::map<std::string, std::vector<std::string>>;

ByCategory group_by_category(const std::vector<std::string>& ids) {
  ByCategory groups;
  for (const auto& id : ids) groups[category_of(id)].push_back(id);
  return groups;
}

void shuffle(std::vector<std::string>& items, nn::Rng& rng) {
  for (std::size_t i = items.size(); i > 1; --i)
    std::swap(items[i - 1], items[rng.below(static_cast<uint32_t>(i))]);
}

// Largest-remainder share of `total` among the groups, proportional to their sizes.
std::map<std::string, int> proportional_shares(const ByCategory& groups, int total) {
  std::size_t n = 0;
  for (const auto& [cat, ids] : groups) n += ids.size();
  std::map<std::string, int> shares;
  std::vector<std::pair<double, std::string>> remainders;
  int given = 0;
  for (const auto& [cat, ids] : groups) {
    const double exact = static_cast<double>(total) * ids.size() / static_cast<double>(n);
    const int whole = static_cast<int>(std::floor(exact));
    shares[cat] = whole;
    given += whole;
    remainders.emplace_back(exact - whole, cat);
  }
  // Largest fraction first; ties in category name order (stable on the name-sorted list).
  std::stable_sort(remainders.begin(), remainders.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  for (std::size_t i = 0; given < total && i < remainders.size(); ++i, ++given)
    ++shares[remainders[i].second];
  return shares;
}

std::vector<std::string> sorted(std::vector<std::string> v) {
  std::sort(v.begin(), v.end());
  return v;
}

nn::Rng rng_for(const std::string& purpose, int64_t seed, const std::string& category) {
  return nn::Rng(seed_from_key("splits/" + purpose + "/" + std::to_string(seed) + "/" + category));
}

std::vector<std::string> string_list(const nlohmann::json& json, const std::string& key,
                                     const std::string& origin) {
  if (!json.contains(key) || !json[key].is_array())
    throw std::runtime_error(origin + ": key '" + key + "': expected an array of frame ids");
  std::vector<std::string> out;
  for (const auto& item : json[key]) {
    if (!item.is_string())
      throw std::runtime_error(origin + ": key '" + key + "': expected frame id strings, got " +
                               item.dump());
    out.push_back(item.get<std::string>());
  }
  return out;
}

}  // namespace

std::vector<std::string> Splits::fold_train(int k) const {
  if (k < 0 || k >= static_cast<int>(folds.size()))
    throw std::runtime_error("splits: fold " + std::to_string(k) + " out of range (have " +
                             std::to_string(folds.size()) + " folds)");
  std::vector<std::string> out;
  for (int j = 0; j < static_cast<int>(folds.size()); ++j)
    if (j != k) out.insert(out.end(), folds[j].begin(), folds[j].end());
  return sorted(std::move(out));
}

std::string category_of(const std::string& frame_id) {
  const std::size_t underscore = frame_id.find('_');
  if (underscore == std::string::npos || underscore == 0)
    throw std::runtime_error("frame id '" + frame_id +
                             "': expected <category>_<number>, e.g. um_000000");
  return frame_id.substr(0, underscore);
}

std::vector<std::string> select_frames(std::vector<std::string> frame_ids, int max_frames) {
  std::sort(frame_ids.begin(), frame_ids.end());
  const auto dup = std::adjacent_find(frame_ids.begin(), frame_ids.end());
  if (dup != frame_ids.end()) throw std::runtime_error("frame id '" + *dup + "' appears twice");
  if (max_frames > 0 && static_cast<int>(frame_ids.size()) > max_frames)
    frame_ids.resize(static_cast<std::size_t>(max_frames));
  return frame_ids;
}

int scaled_test_frames(int test_frames, int n_frames) {
  if (n_frames >= kReferenceFrames) return test_frames;
  return static_cast<int>(std::lround(static_cast<double>(test_frames) * n_frames / kReferenceFrames));
}

int test_frame_count(const SplitOptions& options, int n) {
  const int n_test = scaled_test_frames(options.test_frames, n);
  const std::string scaled =
      n < kReferenceFrames ? " (data.test_frames " + std::to_string(options.test_frames) + " scaled to " +
                                 std::to_string(n) + " frames: round(" + std::to_string(options.test_frames) +
                                 " x " + std::to_string(n) + " / " + std::to_string(kReferenceFrames) + ") = " +
                                 std::to_string(n_test) + ")"
                           : std::string();
  if (n_test == 0)
    throw std::runtime_error(
        "data.test_frames: " + std::to_string(n_test) + " test frames of " + std::to_string(n) + scaled +
        "; every run is scored on its test frames, so raise data.test_frames (it counts frames of "
        "KITTI's " + std::to_string(kReferenceFrames) + "; a smaller dataset keeps that ratio: at least " +
        std::to_string(static_cast<int>(std::ceil(0.5 * kReferenceFrames / std::max(n, 1)))) +
        " gives one test frame of " + std::to_string(n) + ") or use more frames");
  const int min_trainval = std::max(options.folds, 2);
  if (n - n_test < min_trainval)
    throw std::runtime_error("data.test_frames: " + std::to_string(n_test) + " test frames of " +
                             std::to_string(n) + scaled + " leave " + std::to_string(n - n_test) +
                             " frames for training, fewer than " + std::to_string(min_trainval) +
                             " (data.folds = " + std::to_string(options.folds) +
                             "): lower data.test_frames or data.folds, or use more frames");
  return n_test;
}

Splits make_splits(const std::vector<std::string>& frame_ids, const SplitOptions& options) {
  if (options.test_frames < 0)
    throw std::runtime_error("data.test_frames: expected >= 0, got " + std::to_string(options.test_frames));
  if (options.folds < 0 || options.folds == 1)
    throw std::runtime_error("data.folds: expected 0 (no cross-validation) or at least 2, got " +
                             std::to_string(options.folds));
  if (!(options.val_fraction > 0.0 && options.val_fraction < 1.0))
    throw std::runtime_error("data.val_fraction: expected a number in (0, 1), got " +
                             std::to_string(options.val_fraction));
  if (options.max_frames < 0)
    throw std::runtime_error("data.max_frames: expected >= 0, got " + std::to_string(options.max_frames));

  const std::vector<std::string> ids = select_frames(frame_ids, options.max_frames);
  const int n = static_cast<int>(ids.size());
  const int n_test = test_frame_count(options, n);

  Splits s;
  s.seed = options.seed;
  ByCategory groups = group_by_category(ids);
  const auto test_shares = proportional_shares(groups, n_test);
  ByCategory remaining;
  for (auto& [cat, members] : groups) {
    nn::Rng rng = rng_for("test", options.seed, cat);
    shuffle(members, rng);
    const int k = test_shares.at(cat);
    s.test.insert(s.test.end(), members.begin(), members.begin() + k);
    remaining[cat].assign(members.begin() + k, members.end());
  }
  for (const auto& [cat, members] : remaining) s.trainval.insert(s.trainval.end(), members.begin(), members.end());

  if (options.folds >= 2) {
    s.folds.assign(static_cast<std::size_t>(options.folds), {});
    std::size_t next = 0;
    for (const auto& [cat, members] : remaining)
      for (const auto& id : members) s.folds[next++ % s.folds.size()].push_back(id);
    for (auto& fold : s.folds) fold = sorted(std::move(fold));
  }

  const int n_trainval = static_cast<int>(s.trainval.size());
  const int n_val = std::clamp(static_cast<int>(std::lround(options.val_fraction * n_trainval)), 1,
                               n_trainval - 1);
  ByCategory val_pool;
  for (const auto& [cat, members] : remaining)
    if (!members.empty()) val_pool[cat] = members;
  const auto val_shares = proportional_shares(val_pool, n_val);
  for (auto& [cat, members] : val_pool) {
    nn::Rng rng = rng_for("val", options.seed, cat);
    shuffle(members, rng);
    const int k = val_shares.at(cat);
    s.val.insert(s.val.end(), members.begin(), members.begin() + k);
    s.train.insert(s.train.end(), members.begin() + k, members.end());
  }
  s.test = sorted(std::move(s.test));
  s.trainval = sorted(std::move(s.trainval));
  s.train = sorted(std::move(s.train));
  s.val = sorted(std::move(s.val));
  return s;
}

nlohmann::json splits_to_json(const Splits& s) {
  nlohmann::json j;
  j["seed"] = s.seed;
  j["test"] = s.test;
  j["trainval"] = s.trainval;
  j["folds"] = s.folds;
  j["train"] = s.train;
  j["val"] = s.val;
  return j;
}

Splits splits_from_json(const nlohmann::json& json, const std::string& origin) {
  if (!json.is_object()) throw std::runtime_error(origin + ": expected a JSON object");
  Splits s;
  if (!json.contains("seed") || !json["seed"].is_number_integer())
    throw std::runtime_error(origin + ": key 'seed': expected an integer");
  s.seed = json["seed"].get<int64_t>();
  s.test = string_list(json, "test", origin);
  s.trainval = string_list(json, "trainval", origin);
  s.train = string_list(json, "train", origin);
  s.val = string_list(json, "val", origin);
  if (!json.contains("folds") || !json["folds"].is_array())
    throw std::runtime_error(origin + ": key 'folds': expected an array of arrays of frame ids");
  for (std::size_t k = 0; k < json["folds"].size(); ++k) {
    nlohmann::json holder = {{"fold", json["folds"][k]}};
    s.folds.push_back(string_list(holder, "fold", origin + ": folds[" + std::to_string(k) + "]"));
  }
  // A hand-edited file must still be a leak-free partition.
  std::set<std::string> test_set(s.test.begin(), s.test.end());
  std::multiset<std::string> in_folds;
  for (const auto& fold : s.folds) in_folds.insert(fold.begin(), fold.end());
  for (const auto& id : s.trainval) {
    if (test_set.count(id))
      throw std::runtime_error(origin + ": frame '" + id + "' is in both 'test' and 'trainval'");
    if (!s.folds.empty() && in_folds.count(id) != 1)
      throw std::runtime_error(origin + ": frame '" + id + "' must be in exactly one fold");
  }
  if (!s.folds.empty() && in_folds.size() != s.trainval.size())
    throw std::runtime_error(origin + ": key 'folds': must partition 'trainval'");
  std::vector<std::string> train_val = s.train;
  train_val.insert(train_val.end(), s.val.begin(), s.val.end());
  if (sorted(train_val) != sorted(s.trainval))
    throw std::runtime_error(origin + ": keys 'train' and 'val': must partition 'trainval'");
  return s;
}

void save_splits(const std::string& path, const Splits& splits) {
  nn::write_file_atomic(path, splits_to_json(splits).dump(2) + "\n");
}

Splits load_splits(const std::string& path) {
  const std::string text = nn::read_file(path);
  nlohmann::json json;
  try {
    json = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    throw std::runtime_error(path + ": not valid JSON: " + e.what());
  }
  return splits_from_json(json, path);
}

}  // namespace roadfuse::data
