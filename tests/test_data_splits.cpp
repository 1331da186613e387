#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "data/splits.h"
#include "nn/atomic_file.h"
#include "tests/test_helpers.h"

using namespace roadfuse::data;

namespace {

// KITTI road's category sizes: 95 um, 96 umm, 98 uu (289 frames).
std::vector<std::string> kitti_like_ids(int um = 95, int umm = 96, int uu = 98) {
  std::vector<std::string> ids;
  auto add = [&](const std::string& cat, int n) {
    for (int i = 0; i < n; ++i) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%s_%06d", cat.c_str(), i);
      ids.push_back(buf);
    }
  };
  add("uu", uu);
  add("um", um);
  add("umm", umm);
  return ids;
}

std::map<std::string, int> count_by_category(const std::vector<std::string>& ids) {
  std::map<std::string, int> counts;
  for (const auto& id : ids) ++counts[category_of(id)];
  return counts;
}

std::set<std::string> as_set(const std::vector<std::string>& v) { return {v.begin(), v.end()}; }

// Disjointness, coverage and stratification of one split.
void check_splits(const std::vector<std::string>& ids, const Splits& s, const SplitOptions& o) {
  const std::set<std::string> all = as_set(ids);
  REQUIRE(std::is_sorted(s.test.begin(), s.test.end()));
  REQUIRE(std::is_sorted(s.trainval.begin(), s.trainval.end()));
  // test and trainval partition the dataset.
  REQUIRE(s.test.size() + s.trainval.size() == all.size());
  std::set<std::string> seen = as_set(s.test);
  for (const auto& id : s.trainval) REQUIRE(seen.insert(id).second);
  REQUIRE(seen == all);
  REQUIRE(static_cast<int>(s.test.size()) == scaled_test_frames(o.test_frames, static_cast<int>(ids.size())));
  // The folds partition trainval, sizes within one, per-category counts within one.
  REQUIRE(static_cast<int>(s.folds.size()) == o.folds);
  std::set<std::string> in_folds;
  std::size_t smallest = SIZE_MAX, largest = 0;
  std::map<std::string, std::pair<int, int>> per_category_range;
  for (int k = 0; k < o.folds; ++k) {
    const auto& fold = s.folds[k];
    smallest = std::min(smallest, fold.size());
    largest = std::max(largest, fold.size());
    for (const auto& id : fold) REQUIRE(in_folds.insert(id).second);
    const auto counts = count_by_category(fold);
    for (const auto& [cat, total] : count_by_category(s.trainval)) {
      const int c = counts.count(cat) ? counts.at(cat) : 0;
      auto [it, fresh] = per_category_range.try_emplace(cat, c, c);
      it->second.first = std::min(it->second.first, c);
      it->second.second = std::max(it->second.second, c);
    }
    // fold_train is the complement of the fold within trainval.
    const auto train = s.fold_train(k);
    REQUIRE(train.size() + fold.size() == s.trainval.size());
    for (const auto& id : train) REQUIRE_FALSE(as_set(fold).count(id));
  }
  if (o.folds > 0) {
    REQUIRE(in_folds == as_set(s.trainval));
    REQUIRE(largest - smallest <= 1);
  }
  for (const auto& [cat, range] : per_category_range) REQUIRE(range.second - range.first <= 1);
  // train/val partition trainval.
  REQUIRE(s.train.size() + s.val.size() == s.trainval.size());
  std::set<std::string> train_val = as_set(s.train);
  for (const auto& id : s.val) REQUIRE(train_val.insert(id).second);
  REQUIRE(train_val == as_set(s.trainval));
  const double expected_val = o.val_fraction * s.trainval.size();
  REQUIRE(std::abs(static_cast<double>(s.val.size()) - expected_val) <= 1.0);
  // Stratification: each category gets its proportional share of test and val, within one.
  const auto all_counts = count_by_category(ids), test_counts = count_by_category(s.test);
  for (const auto& [cat, n] : all_counts) {
    const double share = static_cast<double>(s.test.size()) * n / ids.size();
    const int got = test_counts.count(cat) ? test_counts.at(cat) : 0;
    REQUIRE(std::abs(got - share) < 1.0);
  }
  const auto trainval_counts = count_by_category(s.trainval), val_counts = count_by_category(s.val);
  for (const auto& [cat, n] : trainval_counts) {
    const double share = static_cast<double>(s.val.size()) * n / s.trainval.size();
    const int got = val_counts.count(cat) ? val_counts.at(cat) : 0;
    REQUIRE(std::abs(got - share) < 1.0);
  }
}

}  // namespace

TEST_CASE("data: KITTI-sized splits hold out 89 stratified test frames", "[data][splits]") {
  const auto ids = kitti_like_ids();
  SplitOptions o;
  const Splits s = make_splits(ids, o);
  REQUIRE(s.test.size() == 89);
  REQUIRE(s.trainval.size() == 200);
  REQUIRE(s.val.size() == 60);  // 0.3 of 200, the thesis' 600/2000 before the x10 expansion
  check_splits(ids, s, o);
  const auto test_counts = count_by_category(s.test);
  REQUIRE(test_counts.at("um") == 29);   // 89 * 95 / 289 = 29.26
  REQUIRE(test_counts.at("umm") == 30);  // 29.57
  REQUIRE(test_counts.at("uu") == 30);   // 30.17
}

TEST_CASE("data: split properties over seeds, sizes and fold counts", "[data][splits]") {
  for (int seed : {0, 1, 7, 12345}) {
    for (auto [um, umm, uu] : std::vector<std::tuple<int, int, int>>{{95, 96, 98}, {10, 3, 7}, {40, 0, 22}, {4, 4, 4}}) {
      for (int folds : {0, 2, 5}) {
        const auto ids = kitti_like_ids(um, umm, uu);
        SplitOptions o;
        o.seed = seed;
        o.folds = folds;
        INFO("seed " << seed << " sizes " << um << "/" << umm << "/" << uu << " folds " << folds);
        check_splits(ids, make_splits(ids, o), o);
      }
    }
  }
}

TEST_CASE("data: splits are deterministic per seed and independent of input order", "[data][splits]") {
  auto ids = kitti_like_ids();
  SplitOptions o;
  o.seed = 3;
  const Splits a = make_splits(ids, o);
  std::reverse(ids.begin(), ids.end());
  const Splits b = make_splits(ids, o);
  REQUIRE(splits_to_json(a) == splits_to_json(b));
  o.seed = 4;
  const Splits c = make_splits(ids, o);
  REQUIRE(a.test != c.test);
  REQUIRE(a.folds != c.folds);
  REQUIRE(a.val != c.val);
}

TEST_CASE("data: small datasets keep the 89/289 test ratio", "[data][splits]") {
  REQUIRE(scaled_test_frames(89, 289) == 89);
  REQUIRE(scaled_test_frames(89, 1000) == 89);
  REQUIRE(scaled_test_frames(89, 100) == 31);
  REQUIRE(scaled_test_frames(89, 20) == 6);
  REQUIRE(scaled_test_frames(0, 20) == 0);
  const auto ids = kitti_like_ids(8, 6, 6);
  const Splits s = make_splits(ids, SplitOptions{});
  REQUIRE(s.test.size() == 6);
  REQUIRE(s.trainval.size() == 14);
}

TEST_CASE("data: max_frames keeps the first frames in id order", "[data][splits]") {
  const auto ids = kitti_like_ids(10, 10, 10);
  SplitOptions o;
  o.max_frames = 12;
  const Splits s = make_splits(ids, o);
  std::vector<std::string> used = s.test;
  used.insert(used.end(), s.trainval.begin(), s.trainval.end());
  std::sort(used.begin(), used.end());
  REQUIRE(used == select_frames(ids, 12));
  REQUIRE(used.front() == "um_000000");
  REQUIRE(used.back() == "umm_000001");
}

TEST_CASE("data: bad split inputs are errors naming the key", "[data][splits]") {
  const auto ids = kitti_like_ids(2, 2, 1);
  REQUIRE_THROWS_WITH(make_splits(ids, SplitOptions{}), Catch::Contains("data.test_frames"));
  SplitOptions o;
  o.folds = 1;
  REQUIRE_THROWS_WITH(make_splits(kitti_like_ids(), o), Catch::Contains("data.folds"));
  o = SplitOptions{};
  o.val_fraction = 1.0;
  REQUIRE_THROWS_WITH(make_splits(kitti_like_ids(), o), Catch::Contains("data.val_fraction"));
  // 3 test frames of KITTI's 289 scale to 0 of 12: refused up front, saying how it scales.
  SplitOptions few;
  few.test_frames = 3;
  REQUIRE_THROWS_WITH(make_splits(kitti_like_ids(4, 4, 4), few),
                      Catch::Contains("data.test_frames: 0 test frames of 12 (data.test_frames 3 scaled to "
                                      "12 frames: round(3 x 12 / 289) = 0)") &&
                          Catch::Contains("every run is scored on its test frames") &&
                          Catch::Contains("at least 13 gives one test frame of 12"));
  few.test_frames = 0;
  REQUIRE_THROWS_WITH(make_splits(kitti_like_ids(), few), Catch::Contains("data.test_frames: 0 test frames of") &&
                                                              Catch::Contains("every run is scored on its test frames"));
  few.test_frames = 9;  // 9 x 12 / 289 rounds to 0 too; 13 gives 1
  REQUIRE_THROWS(make_splits(kitti_like_ids(4, 4, 4), few));
  few.test_frames = 13;
  REQUIRE(make_splits(kitti_like_ids(4, 4, 4), few).test.size() == 1);
  REQUIRE_THROWS_WITH(make_splits({"um_000001", "um_000001", "um_000002"}, SplitOptions{}),
                      Catch::Contains("um_000001"));
  REQUIRE_THROWS_WITH(category_of("000123"), Catch::Contains("000123"));
}

TEST_CASE("data: splits round-trip through an atomically written JSON file", "[data][splits]") {
  const std::filesystem::path dir = roadfuse::test::fresh_dir("splits");
  const std::string path = (dir / "splits.json").string();
  SplitOptions cfg;
  cfg.seed = 9;
  cfg.test_frames = 89;
  cfg.folds = 5;
  cfg.val_fraction = 0.3;
  cfg.max_frames = 0;
  const Splits s = make_splits(kitti_like_ids(), cfg);
  save_splits(path, s);
  const Splits back = load_splits(path);
  REQUIRE(splits_to_json(back) == splits_to_json(s));
  REQUIRE(back.seed == 9);
  REQUIRE(back.folds.size() == 5);
  REQUIRE(std::filesystem::directory_iterator(dir) != std::filesystem::directory_iterator());
  for (const auto& entry : std::filesystem::directory_iterator(dir)) REQUIRE(entry.path().filename() == "splits.json");

  // A hand-edited file that leaks a test frame into trainval is rejected.
  nlohmann::json leaked = splits_to_json(s);
  leaked["trainval"].push_back(s.test.front());
  roadfuse::nn::write_file_atomic(path, leaked.dump());
  REQUIRE_THROWS_WITH(load_splits(path), Catch::Contains(s.test.front()) && Catch::Contains(path));
  roadfuse::nn::write_file_atomic(path, "{ not json");
  REQUIRE_THROWS_WITH(load_splits(path), Catch::Contains(path));
  std::filesystem::remove_all(dir);
}
