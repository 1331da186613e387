#include <catch2/catch.hpp>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <set>

#include "data/cache.h"
#include "data/crc32c.h"
#include "data/calib.h"
#include "data/lidar_images.h"
#include "data/pointcloud.h"
#include "data/hash.h"
#include "nn/atomic_file.h"
#include "nn/threads.h"
#include "tests/test_helpers.h"

using namespace roadfuse;
using namespace roadfuse::data;
using roadfuse::test::ScratchDir;
namespace fs = std::filesystem;

namespace {

constexpr int kFullHeight = 30, kFullWidth = 44;

std::vector<std::string> tiny_ids() {
  return {"um_000000", "um_000001", "um_000002", "umm_000000", "umm_000001",
          "umm_000002", "uu_000000", "uu_000001", "uu_000002"};
}

// A frame whose content depends on its id, with rgb, "alt" and masks derived from one field.
Frame tiny_frame(const std::string& id) {
  const double phase = static_cast<double>(fnv1a64(id) % 1000) / 100.0;
  Frame f;
  f.id = id;
  f.category = category_of(id);
  f.rgb.create(kFullHeight, kFullWidth, CV_8UC3);
  f.road.create(kFullHeight, kFullWidth, CV_8U);
  f.valid.create(kFullHeight, kFullWidth, CV_8U);
  f.lidar_valid = cv::Mat::ones(kFullHeight, kFullWidth, CV_8U);
  cv::Mat alt(kFullHeight, kFullWidth, CV_32F);
  for (int y = 0; y < kFullHeight; ++y)
    for (int x = 0; x < kFullWidth; ++x) {
      const double v = 0.5 + 0.45 * std::sin(0.2 * x + phase) * std::cos(0.17 * y - phase);
      f.rgb.at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uint8_t>(255 * v),
                                            cv::saturate_cast<uint8_t>(40 + x),
                                            cv::saturate_cast<uint8_t>(255 * (1 - v)));
      alt.at<float>(y, x) = static_cast<float>(-1.7 + v);
      f.road.at<uint8_t>(y, x) = v > 0.5;
      f.valid.at<uint8_t>(y, x) = y >= 3;
    }
  f.lidar["alt"] = alt;
  return f;
}

cv::Mat tiny_normalize(const std::string& modality, const cv::Mat& raw) {
  cv::Mat out;
  if (modality == "rgb") {
    cv::Mat rgb;
    cv::cvtColor(raw, rgb, cv::COLOR_BGR2RGB);
    rgb.convertTo(out, CV_32FC3, 1.0 / 255.0);
  } else {
    raw.convertTo(out, CV_32F, 1.0 / 6.0, 3.0 / 6.0);
  }
  return out;
}

struct TinySource {
  std::shared_ptr<std::atomic<int>> loads = std::make_shared<std::atomic<int>>(0);
  FrameSource source() const {
    FrameSource s;
    s.list_ids = [] { return tiny_ids(); };
    auto counter = loads;
    s.load = [counter](const std::string& id) {
      ++*counter;
      return tiny_frame(id);
    };
    s.normalize = tiny_normalize;
    return s;
  }
};

DataOptions tiny_config(const fs::path& cache_dir) {
  DataOptions o;
  o.root = "datasets/tiny";
  o.inputs = {"rgb", "alt"};
  o.height = 15;
  o.width = 22;
  o.cache_dir = cache_dir.string();
  o.split.seed = 0;
  o.split.test_frames = 89;  // 89 * 9 / 289 -> 3 test frames
  o.split.folds = 2;
  o.split.val_fraction = 0.3;
  o.split.max_frames = 0;
  o.augment.mode = "offline";
  o.augment.copies = 4;
  o.augment.mirror = true;
  o.augment.elastic_alpha = 6.0;
  o.augment.elastic_sigma = 2.0;
  o.augment.brightness = 0.2;
  o.augment.contrast = 0.2;
  o.lidar.adi_radius = 3;
  o.lidar.alt_clip_percentile = 0;
  return o;
}

// The sample the cache should hold, from the public pieces (resize, plan, normalise).
std::vector<float> expected_input(const Frame& small, const AugmentPlan& plan, const AugmentOptions& o) {
  const Frame f = apply_plan(small, plan, o);
  std::vector<cv::Mat> planes;
  cv::split(tiny_normalize("rgb", f.rgb), planes);
  planes.push_back(tiny_normalize("alt", f.lidar.at("alt")));
  std::vector<float> out;
  for (const auto& p : planes) out.insert(out.end(), p.begin<float>(), p.end<float>());
  return out;
}

Frame resized_tiny(const std::string& id, int h, int w) {
  const Frame f = tiny_frame(id);
  Frame s = f;
  cv::resize(f.rgb, s.rgb, {w, h}, 0, 0, cv::INTER_AREA);
  cv::resize(f.road, s.road, {w, h}, 0, 0, cv::INTER_NEAREST_EXACT);
  cv::resize(f.valid, s.valid, {w, h}, 0, 0, cv::INTER_NEAREST_EXACT);
  cv::resize(f.lidar_valid, s.lidar_valid, {w, h}, 0, 0, cv::INTER_NEAREST_EXACT);
  cv::resize(f.lidar.at("alt"), s.lidar["alt"], {w, h}, 0, 0,
             w < f.rgb.cols || h < f.rgb.rows ? cv::INTER_AREA : cv::INTER_LINEAR);
  return s;
}

std::set<std::string> sources_of(const CacheView& c, const std::vector<int>& indices) {
  std::set<std::string> out;
  for (int i : indices) out.insert(c.info(i).source);
  return out;
}

}  // namespace

TEST_CASE("data: cache read back equals the samples written", "[data][cache]") {
  ScratchDir tmp("cache_roundtrip");
  const DataOptions cfg = tiny_config(tmp.path / "cache");
  TinySource tiny;
  bool built = false;
  const CacheView cache = prepare(cfg, tiny.source(), &built);
  REQUIRE(built);
  REQUIRE(*tiny.loads == 9);
  REQUIRE(cache.dir() == cache_dir_for(cfg));
  REQUIRE(fs::path(cache.dir()).filename() == cache_hash(cfg));
  REQUIRE(cache.channels() == 4);
  REQUIRE(cache.height() == 15);
  REQUIRE(cache.width() == 22);
  REQUIRE(cache.splits().test.size() == 3);
  REQUIRE(cache.size() == 3 + 6 * 4);  // test frames once, train/val frames x4
  REQUIRE(cache.test().size() == 3);

  const AugmentOptions o = cfg.augment;
  const std::size_t plane = 15 * 22;
  for (int i = 0; i < cache.size(); ++i) {
    const SampleInfo& info = cache.info(i);
    INFO("sample " << info.id);
    REQUIRE(reinterpret_cast<std::uintptr_t>(cache.input(i)) % 64 == 0);
    REQUIRE(info.category == category_of(info.source));
    const Frame small = resized_tiny(info.source, 15, 22);
    const auto expected = expected_input(small, offline_plan(o, 0, info.source, info.copy), o);
    REQUIRE(std::equal(expected.begin(), expected.end(), cache.input(i)));
    const Frame aug = apply_plan(small, offline_plan(o, 0, info.source, info.copy), o);
    REQUIRE(std::equal(aug.road.begin<uint8_t>(), aug.road.end<uint8_t>(), cache.road(i)));
    REQUIRE(std::equal(aug.valid.begin<uint8_t>(), aug.valid.end<uint8_t>(), cache.valid(i)));
    if (info.copy == 0) {
      // Independently of the augmentation code: the stored original is the resized frame.
      const cv::Vec3b bgr = small.rgb.at<cv::Vec3b>(7, 5);
      REQUIRE(std::abs(cache.input(i)[7 * 22 + 5] - bgr[2] / 255.0) < 1e-6);
      REQUIRE(std::abs(cache.input(i)[3 * plane + 7 * 22 + 5] -
                       (small.lidar.at("alt").at<float>(7, 5) / 6.0 + 0.5)) < 1e-6);
      REQUIRE(cache.valid(i)[1 * 22 + 4] == 0);  // nearest: small row 1 <- full row 2 (invalid)
      REQUIRE(cache.valid(i)[8 * 22 + 4] == 1);
    }
    if (info.copy == 1) {
      // Copy 1 is the mirror of copy 0 (the previous sample).
      for (int c = 0; c < 4; ++c)
        for (int x = 0; x < 22; ++x)
          REQUIRE(cache.input(i)[c * plane + 4 * 22 + x] == cache.input(i - 1)[c * plane + 4 * 22 + 21 - x]);
    }
  }
  // Reopening reads the same bytes, with no loading.
  const CacheView again = CacheView::open(cache.dir());
  REQUIRE(again.size() == cache.size());
  REQUIRE(std::equal(cache.input(5), cache.input(5) + 4 * plane, again.input(5)));
  REQUIRE(nn::read_file(cache.dir() + "/splits.json").find(cache.splits().test.front()) != std::string::npos);
}

TEST_CASE("data: cache index lists keep every copy with its source frame", "[data][cache]") {
  ScratchDir tmp("cache_grouping");
  const CacheView cache = prepare(tiny_config(tmp.path / "cache"), TinySource{}.source());
  const Splits& s = cache.splits();
  const std::set<std::string> test_sources(s.test.begin(), s.test.end());
  REQUIRE(sources_of(cache, cache.test()) == test_sources);
  for (int i : cache.test()) REQUIRE(cache.info(i).copy == 0);
  REQUIRE(cache.num_folds() == 2);
  std::vector<int> all_val;
  for (int k = 0; k < cache.num_folds(); ++k) {
    const auto val = cache.fold_val(k), train = cache.fold_train(k);
    REQUIRE(sources_of(cache, val) == std::set<std::string>(s.folds[k].begin(), s.folds[k].end()));
    const auto train_sources = sources_of(cache, train);
    for (const auto& src : sources_of(cache, val)) REQUIRE_FALSE(train_sources.count(src));
    REQUIRE(val.size() + train.size() == cache.trainval().size());
    REQUIRE(val.size() == s.folds[k].size() * 4);  // all four copies of each fold frame
    for (const auto& src : test_sources) REQUIRE_FALSE(train_sources.count(src));
    all_val.insert(all_val.end(), val.begin(), val.end());
  }
  std::sort(all_val.begin(), all_val.end());
  REQUIRE(all_val == cache.trainval());
  // Every sample of a source frame sits on the same side of every split.
  for (int i = 0; i < cache.size(); ++i) {
    const auto& src = cache.info(i).source;
    const bool in_val = std::count(s.val.begin(), s.val.end(), src) > 0;
    const auto val = cache.val();
    REQUIRE((std::find(val.begin(), val.end(), i) != val.end()) == in_val);
  }
  const auto train = cache.train(), val = cache.val();
  REQUIRE(train.size() + val.size() == 6 * 4);
  REQUIRE(cache.originals(val).size() == s.val.size());
  REQUIRE(sources_of(cache, train).size() + sources_of(cache, val).size() == 6);
}

TEST_CASE("data: cache key changes with sample-changing keys only", "[data][cache]") {
  const DataOptions cfg = tiny_config("cache");
  const std::string h = cache_hash(cfg);
  REQUIRE(h.size() == 16);
  auto with = [&](auto change) {
    DataOptions c = cfg;
    change(c);
    return cache_hash(c);
  };
  REQUIRE(with([](DataOptions& c) { c.augment.copies = 5; }) != h);
  REQUIRE(with([](DataOptions& c) { c.augment.elastic_alpha = 7.0; }) != h);
  REQUIRE(with([](DataOptions& c) { c.augment.mode = "online"; }) != h);
  REQUIRE(with([](DataOptions& c) { c.lidar.adi_radius = 2; }) != h);
  REQUIRE(with([](DataOptions& c) { c.lidar.alt_clip_percentile = 5; }) != h);
  REQUIRE(with([](DataOptions& c) { c.split.seed = 1; }) != h);
  REQUIRE(with([](DataOptions& c) { c.height = 16; }) != h);
  REQUIRE(with([](DataOptions& c) { c.inputs = {"rgb"}; }) != h);
  REQUIRE(with([](DataOptions& c) { c.root = "datasets/other"; }) != h);
  REQUIRE(with([](DataOptions& c) { c.split.test_frames = 10; }) != h);
  REQUIRE(with([](DataOptions& c) { c.split.folds = 3; }) != h);
  REQUIRE(with([](DataOptions& c) { c.split.val_fraction = 0.2; }) != h);
  REQUIRE(with([](DataOptions& c) { c.split.max_frames = 4; }) != h);
  // The ego-lane task's samples hold other masks; the road target keeps the key it had before it.
  REQUIRE(with([](DataOptions& c) { c.target = "lane"; }) != h);
  CHECK(cache_key(cfg).count("target") == 0);
  // Not sample-changing, or the same folder spelled differently (6 and 6.0 in a config file:
  // test_train_config).
  REQUIRE(with([](DataOptions& c) { c.cache_dir = "elsewhere"; }) == h);
  REQUIRE(with([](DataOptions& c) { c.root = "datasets/x/../tiny/"; }) == h);
  REQUIRE(with([](DataOptions& c) { c.root = (fs::current_path() / "datasets/tiny").string(); }) == h);
}

TEST_CASE("data: a changed config builds a new cache, an unchanged one is reused", "[data][cache]") {
  ScratchDir tmp("cache_rebuild");
  DataOptions cfg = tiny_config(tmp.path / "cache");
  TinySource tiny;
  bool built = false;
  const CacheView first = prepare(cfg, tiny.source(), &built);
  REQUIRE(built);
  const CacheView reused = prepare(cfg, tiny.source(), &built);
  REQUIRE_FALSE(built);
  REQUIRE(*tiny.loads == 9);
  REQUIRE(reused.dir() == first.dir());
  cfg.augment.copies = 2;
  const CacheView second = prepare(cfg, tiny.source(), &built);
  REQUIRE(built);
  REQUIRE(*tiny.loads == 18);
  REQUIRE(second.dir() != first.dir());
  REQUIRE(second.size() == 3 + 6 * 2);
  REQUIRE(CacheView::is_complete(first.dir()));
}

TEST_CASE("data: an incomplete cache is never used", "[data][cache]") {
  ScratchDir tmp("cache_partial");
  const DataOptions cfg = tiny_config(tmp.path / "cache");
  const std::string dir = cache_dir_for(cfg);
  // A crash mid-build: samples and splits but no index.
  fs::create_directories(dir);
  nn::write_file_atomic(dir + "/samples.bin", std::string(1000, 'x'));
  REQUIRE_FALSE(CacheView::is_complete(dir));
  REQUIRE_THROWS_WITH(CacheView::open(dir), Catch::Contains(dir) && Catch::Contains("not a complete cache"));
  TinySource tiny;
  bool built = false;
  CacheView cache = prepare(cfg, tiny.source(), &built);
  REQUIRE(built);
  REQUIRE(cache.size() == 27);
  // A samples file that no longer matches its index (truncated) is rebuilt too.
  fs::resize_file(dir + "/samples.bin", 100);
  REQUIRE_FALSE(CacheView::is_complete(dir));
  cache = prepare(cfg, tiny.source(), &built);
  REQUIRE(built);
  REQUIRE(CacheView::is_complete(dir));
  // A loader that fails midway leaves no index and no temporary file behind.
  fs::remove(dir + "/index.json");
  FrameSource failing = tiny.source();
  failing.load = [](const std::string& id) {
    if (id == "umm_000001") throw std::runtime_error("image_2/umm_000001.png: cannot read");
    return tiny_frame(id);
  };
  REQUIRE_THROWS_WITH(prepare(cfg, failing), Catch::Contains("umm_000001"));
  REQUIRE_FALSE(CacheView::is_complete(dir));
  for (const auto& entry : fs::directory_iterator(dir))
    REQUIRE(entry.path().filename().string().find(".tmp.") == std::string::npos);
}

TEST_CASE("data: a cache from other dataset files is rebuilt", "[data][cache]") {
  ScratchDir tmp("cache_stamp");
  const DataOptions cfg = tiny_config(tmp.path / "cache");
  TinySource tiny;
  auto stamp = std::make_shared<std::string>("files v1");
  FrameSource source = tiny.source();
  source.fingerprint = [stamp] { return *stamp; };
  bool built = false;
  const CacheView first = prepare(cfg, source, &built);
  REQUIRE(built);
  prepare(cfg, source, &built);
  REQUIRE_FALSE(built);
  REQUIRE(*tiny.loads == 9);
  // The same config over regenerated files: same folder, rebuilt, new stamp stored.
  *stamp = "files v2";
  const CacheView second = prepare(cfg, source, &built);
  REQUIRE(built);
  REQUIRE(*tiny.loads == 18);
  REQUIRE(second.dir() == first.dir());
  prepare(cfg, source, &built);
  REQUIRE_FALSE(built);
  // A source without a fingerprint (hand-made frames) trusts the config alone.
  prepare(cfg, tiny.source(), &built);
  REQUIRE_FALSE(built);
}

TEST_CASE("data: the KITTI source's fingerprint follows the dataset's files", "[data][cache]") {
  ScratchDir tmp("cache_fingerprint");
  const fs::path root = tmp.path / "kitti";
  fs::create_directories(root);
  fs::copy(std::string(ROADFUSE_TEST_DATA) + "/kitti/training", root / "training",
           fs::copy_options::recursive);
  DataOptions cfg;
  cfg.root = root.string();
  const FrameSource source = kitti_frame_source(cfg);
  REQUIRE(source.fingerprint);
  const std::string original = source.fingerprint();
  REQUIRE(original.size() == 16);
  REQUIRE(source.fingerprint() == original);
  // Rewriting a frame's calib with other content changes the stamp.
  const fs::path calib = root / "training" / "calib" / "um_000000.txt";
  const std::string text = nn::read_file(calib.string());
  nn::write_file_atomic(calib.string(), text + "\n");
  const std::string edited = source.fingerprint();
  CHECK(edited != original);
  // So does one more frame.
  fs::copy_file(root / "training" / "image_2" / "um_000000.png", root / "training" / "image_2" / "um_000001.png");
  CHECK(source.fingerprint() != edited);
}

TEST_CASE("data: cache bytes do not depend on the thread count", "[data][cache]") {
  ScratchDir tmp("cache_threads");
  const int saved = nn::num_threads();
  nn::set_num_threads(1);
  const CacheView one = prepare(tiny_config(tmp.path / "one"), TinySource{}.source());
  nn::set_num_threads(2);
  const CacheView two = prepare(tiny_config(tmp.path / "two"), TinySource{}.source());
  nn::set_num_threads(saved);
  REQUIRE(nn::read_file(one.dir() + "/samples.bin") == nn::read_file(two.dir() + "/samples.bin"));
  REQUIRE(nn::read_file(one.dir() + "/splits.json") == nn::read_file(two.dir() + "/splits.json"));
}

TEST_CASE("data: online mode stores originals and augments per epoch", "[data][cache]") {
  ScratchDir tmp("cache_online");
  DataOptions cfg = tiny_config(tmp.path / "cache");
  cfg.augment.mode = "online";
  const CacheView cache = prepare(cfg, TinySource{}.source());
  REQUIRE(cache.size() == 9);
  const std::size_t n = 4 * 15 * 22;
  int changed = 0;
  for (int i : cache.train())
    for (uint64_t epoch = 0; epoch < 4; ++epoch) {
      const Sample s = cache.augmented(i, epoch);
      REQUIRE(s.input.size() == n);
      const AugmentPlan plan = online_plan(cache.augment(), epoch, cache.info(i).source);
      changed += !std::equal(s.input.begin(), s.input.end(), cache.input(i));
      if (plan.identity()) REQUIRE(std::equal(s.input.begin(), s.input.end(), cache.input(i)));
      REQUIRE(cache.augmented(i, epoch).input == s.input);
    }
  REQUIRE(changed > 0);
  for (int i : cache.test()) {
    const Sample s = cache.augmented(i, 3);
    REQUIRE(std::equal(s.input.begin(), s.input.end(), cache.input(i)));
  }
}

TEST_CASE("data: cache errors name the frame or the key", "[data][cache]") {
  ScratchDir tmp("cache_errors");
  DataOptions cfg = tiny_config(tmp.path / "cache");
  cfg.inputs = {"rgb", "depth"};
  REQUIRE_THROWS_WITH(prepare(cfg, TinySource{}.source()), Catch::Contains("depth") && Catch::Contains("um_000000"));
  cfg.inputs = {"rgb", "lidar"};
  REQUIRE_THROWS_WITH(prepare(cfg, TinySource{}.source()), Catch::Contains("data.inputs"));
  cfg.inputs = {"rgb", "rgb"};
  REQUIRE_THROWS_WITH(prepare(cfg, TinySource{}.source()), Catch::Contains("data.inputs"));
  cfg = tiny_config(tmp.path / "cache");
  cfg.height = 0;
  REQUIRE_THROWS_WITH(prepare(cfg, TinySource{}.source()), Catch::Contains("data.height"));
  cfg = tiny_config(tmp.path / "cache");
  FrameSource no_gt = TinySource{}.source();
  no_gt.load = [](const std::string& id) {
    Frame f = tiny_frame(id);
    f.road = cv::Mat();
    return f;
  };
  REQUIRE_THROWS_WITH(prepare(cfg, no_gt), Catch::Contains("road ground truth"));
}

// A KITTI root under `root` whose tiny_ids() frames are all copies of the real um_000000.
void copy_real_frame_as_tiny_ids(const fs::path& root) {
  const fs::path kitti = fs::path(ROADFUSE_TEST_DATA) / "kitti" / "training";
  for (const char* sub : {"image_2", "calib", "velodyne", "gt_image_2"}) fs::create_directories(root / "training" / sub);
  for (const std::string& id : tiny_ids()) {
    const std::string cat = id.substr(0, id.find('_')), num = id.substr(id.find('_') + 1);
    fs::copy_file(kitti / "image_2" / "um_000000.png", root / "training" / "image_2" / (id + ".png"));
    fs::copy_file(kitti / "calib" / "um_000000.txt", root / "training" / "calib" / (id + ".txt"));
    fs::copy_file(kitti / "velodyne" / "um_000000.bin", root / "training" / "velodyne" / (id + ".bin"));
    fs::copy_file(kitti / "gt_image_2" / "um_road_000000.png",
                  root / "training" / "gt_image_2" / (cat + "_road_" + num + ".png"));
  }
}

// tiny_config on RGB + ADI at height x width, over `dir`/kitti (copy_real_frame_as_tiny_ids),
// caching in `dir`/cache.
DataOptions real_frame_rgb_adi_config(const fs::path& dir, int height, int width) {
  copy_real_frame_as_tiny_ids(dir / "kitti");
  DataOptions cfg = tiny_config(dir / "cache");
  cfg.root = (dir / "kitti").string();
  cfg.inputs = {"rgb", "adi"};
  cfg.height = height;
  cfg.width = width;
  return cfg;
}

TEST_CASE("data: a cache with data.lidar.resolution \"network\" holds the maps made on the network's grid", "[data][cache]") {
  ScratchDir tmp("cache_lidar_grid");
  const fs::path root = tmp.path / "kitti";
  const fs::path kitti = fs::path(ROADFUSE_TEST_DATA) / "kitti" / "training";
  DataOptions cfg = real_frame_rgb_adi_config(tmp.path, 125, 414);
  DataOptions image = cfg;
  cfg.lidar.resolution = "network";
  const LidarImageOptions grid = lidar_image_options(cfg);
  CHECK(grid.grid_width == 414);
  CHECK(grid.grid_height == 125);
  CHECK(lidar_image_options(image).grid_width == 0);
  CHECK(cache_hash(cfg) != cache_hash(image));
  // The key is written only when set: caches of configs without it keep their hash.
  CHECK(cache_key(image).at("lidar").count("resolution") == 0);

  const CacheView cache = prepare(cfg);  // through the augmentation (mirror, elastic) at 414x125
  const PointCloud cloud = read_point_cloud((kitti / "velodyne" / "um_000000.bin").string());
  const Calib calib = read_calib((kitti / "calib" / "um_000000.txt").string());
  const cv::Mat adi = normalize_modality("adi", make_lidar_images(cloud, calib, 1242, 375, grid).adi);
  const cv::Mat image_adi = normalize_modality(
      "adi", load_frame(root.string(), "training", "um_000000", lidar_image_options(image)).lidar.at("adi"));
  cv::Mat shrunk;
  cv::resize(image_adi, shrunk, adi.size(), 0, 0, cv::INTER_AREA);
  const std::size_t plane = 125 * 414;
  int originals = 0;
  for (int i = 0; i < cache.size(); ++i) {
    if (cache.info(i).copy != 0) continue;
    ++originals;
    const cv::Mat stored(125, 414, CV_32F, const_cast<float*>(cache.input(i) + 3 * plane));
    REQUIRE(cv::norm(stored, adi, cv::NORM_INF) == 0);
    REQUIRE(cv::norm(stored, shrunk, cv::NORM_INF) > 0.1);  // not the image-resolution maps
  }
  CHECK(originals == 9);
}

TEST_CASE("data: a cache with data.lidar.adi_scale \"log\" holds the log-scaled ADI of the same samples", "[data][cache]") {
  ScratchDir tmp("cache_adi_scale");
  const DataOptions linear = real_frame_rgb_adi_config(tmp.path, 64, 208);
  DataOptions log = linear;
  log.lidar.adi_scale = "log";
  CHECK(cache_hash(log) != cache_hash(linear));
  // The key is written only when set: caches of configs without it keep their hash.
  CHECK(cache_key(linear).at("lidar").count("adi_scale") == 0);
  CHECK(cache_key(log).at("lidar").at("adi_scale") == "log");

  // The same frames, augmentation plans (mirror, elastic) and resizing: only the ADI plane's
  // scale differs, so each stored log value is ln(1 + 100 x linear) / ln(101) below saturation.
  const CacheView a = prepare(linear), b = prepare(log);
  REQUIRE(a.size() == b.size());
  REQUIRE(a.size() > 9);
  const std::size_t plane = 64 * 208;
  double largest_gap = 0;
  int compared = 0, spread = 0;
  for (int i = 0; i < a.size(); ++i) {
    REQUIRE(std::memcmp(a.input(i), b.input(i), 3 * plane * sizeof(float)) == 0);  // RGB
    const float* lin = a.input(i) + 3 * plane;
    const float* lg = b.input(i) + 3 * plane;
    for (std::size_t p = 0; p < plane; ++p) {
      if (lin[p] >= 1.0f) {
        REQUIRE(lg[p] == 1.0f);
        continue;
      }
      const double want = std::log1p(100.0 * lin[p]) / std::log(101.0);
      largest_gap = std::max(largest_gap, std::abs(lg[p] - want));
      ++compared;
      if (lin[p] > 0.001f && lin[p] < 0.05f && lg[p] > 5 * lin[p]) ++spread;
    }
  }
  CHECK(largest_gap < 2e-5);
  CHECK(compared > 100000);
  CHECK(spread > 10000);  // many road-level pixels, spread out by the log scale
}

TEST_CASE("data: CRC-32C gives the known values, by table and by instruction", "[data][cache][crc]") {
  const std::string digits = "123456789";
  std::vector<unsigned char> zeros(32, 0), ones(32, 0xFF), up(32), down(32);
  for (int i = 0; i < 32; ++i) up[i] = static_cast<unsigned char>(i), down[i] = static_cast<unsigned char>(31 - i);
  // RFC 3720 B.4 and the common check value.
  for (auto crc : {&crc32c, &crc32c_portable}) {
    CHECK(crc(digits.data(), digits.size(), 0) == 0xE3069283u);
    CHECK(crc(zeros.data(), zeros.size(), 0) == 0x8A9136AAu);
    CHECK(crc(ones.data(), ones.size(), 0) == 0x62A8AB43u);
    CHECK(crc(up.data(), up.size(), 0) == 0x46DD794Eu);
    CHECK(crc(down.data(), down.size(), 0) == 0x113FDB5Cu);
    CHECK(crc(digits.data(), 0, 0) == 0u);
    // Continuing a value is the checksum of the concatenation.
    CHECK(crc(digits.data() + 4, 5, crc(digits.data(), 4, 0)) == 0xE3069283u);
  }
  // Both paths agree at every length and alignment (the word loop and the byte tail).
  std::vector<unsigned char> bytes(300);
  for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<unsigned char>(fnv1a64(std::to_string(i)));
  for (std::size_t begin = 0; begin < 9; ++begin)
    for (std::size_t n = 0; n + begin <= bytes.size(); n += 7)
      REQUIRE(crc32c(bytes.data() + begin, n) == crc32c_portable(bytes.data() + begin, n));
  INFO("hardware path: " << crc32c_hardware());
}

TEST_CASE("data: a corrupted cache record is an error naming the file, the record and the rebuild",
          "[data][cache][crc]") {
  ScratchDir tmp("cache_crc");
  const DataOptions cfg = tiny_config(tmp.path / "cache");
  TinySource tiny;
  const CacheView cache = prepare(cfg, tiny.source());
  const std::string dir = cache.dir();
  const std::string samples = dir + "/samples.bin";
  const std::size_t record = cache.record_bytes();
  // The checksum adds bytes to the record only: inputs, road and valid are where they were.
  CHECK(record == (15 * 22 * 4 * 4 + 2 * 15 * 22 + 4 + 63) / 64 * 64);
  const int test_record = cache.test().front();
  const int train_record = cache.fold_train(0).back();
  const std::string original = nn::read_file(samples);
  for (const int k : {test_record, train_record}) {
    for (const std::size_t at : {std::size_t(40), record - 64}) {  // in the planes; in the masks/CRC
      std::string bytes = original;
      std::memset(&bytes[static_cast<std::size_t>(k) * record + at], 0xFF, 40);
      nn::write_file_atomic(samples, bytes);
      const std::string record_k = "record " + std::to_string(k) + " (sample " + cache.info(k).id;
      const std::string remedy = "Delete the folder " + dir;
#define CORRUPT_RECORD                                                                            \
  (Catch::Contains(samples) && Catch::Contains(record_k) && Catch::Contains("checksum") && \
   Catch::Contains("roadfuse prepare") && Catch::Contains(remedy))
      CHECK_THROWS_WITH(CacheView::open(dir), CORRUPT_RECORD);
      // A training run opens it through prepare: refused too, never used nor rebuilt silently.
      CHECK_THROWS_WITH(prepare(cfg, tiny.source()), CORRUPT_RECORD);
#undef CORRUPT_RECORD
    }
  }
  // One flipped bit is enough.
  std::string bytes = original;
  bytes[static_cast<std::size_t>(train_record) * record + 5] ^= 0x10;
  nn::write_file_atomic(samples, bytes);
  CHECK_THROWS_WITH(CacheView::open(dir), Catch::Contains("record " + std::to_string(train_record)));
  // Deleting the cache (what the message says) rebuilds the same bytes.
  fs::remove_all(dir);
  bool built = false;
  prepare(cfg, tiny.source(), &built);
  CHECK(built);
  CHECK(nn::read_file(samples) == original);
}

TEST_CASE("data: a cache index whose layout does not fit its inputs is refused, an old format rebuilt",
          "[data][cache][crc]") {
  ScratchDir tmp("cache_layout");
  const DataOptions cfg = tiny_config(tmp.path / "cache");
  TinySource tiny;
  const std::string dir = prepare(cfg, tiny.source()).dir();
  const std::string index_path = dir + "/index.json";
  const nlohmann::json index = nlohmann::json::parse(nn::read_file(index_path));
  CHECK(index.at("checksum") == "crc32c");
  CHECK(index.at("format") == 4);
  for (const auto& [key, value] : std::vector<std::pair<std::string, nlohmann::json>>{
           {"road_offset", index.at("road_offset").get<int>() + 4},
           {"crc_offset", index.at("crc_offset").get<int>() - 4},
           {"channels", 3},
           {"height", 16},
           {"checksum", "none"}}) {
    nlohmann::json edited = index;
    edited[key] = value;
    nn::write_file_atomic(index_path, edited.dump());
    INFO(key);
    CHECK_THROWS_WITH(CacheView::open(dir), Catch::Contains(index_path));
  }
  // A cache of the format before the checksums is not read: prepare builds it again.
  nlohmann::json old = index;
  old["format"] = 3;
  old.erase("checksum");
  old.erase("crc_offset");
  nn::write_file_atomic(index_path, old.dump());
  CHECK_FALSE(CacheView::is_complete(dir));
  bool built = false;
  prepare(cfg, tiny.source(), &built);
  CHECK(built);
}
