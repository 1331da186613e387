#include "data/cache.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <stdexcept>

#include "data/crc32c.h"
#include "data/hash.h"
#include "data/modality.h"
#include "data/network_input.h"
#include "nn/atomic_file.h"
#include "nn/threads.h"

namespace roadfuse::data {

namespace fs = std::filesystem;

namespace {

// 2: LiDAR maps shrunk with INTER_AREA; 3: centred nearest for masks; 4: a CRC-32C per record
constexpr int kFormat = 4;
constexpr std::size_t kRecordAlign = 64;
constexpr int kMaxSide = 1 << 16;  // a cache index's height or width beyond this is malformed
const char* kIndexFile = "index.json";
const char* kSamplesFile = "samples.bin";
const char* kSplitsFile = "splits.json";

// Every number as a double, so 34 and 34.0 give the same key.
nlohmann::json canonical_numbers(const nlohmann::json& j) {
  if (j.is_number()) return j.get<double>();
  if (j.is_object()) {
    nlohmann::json out = nlohmann::json::object();
    for (auto it = j.begin(); it != j.end(); ++it) out[it.key()] = canonical_numbers(it.value());
    return out;
  }
  if (j.is_array()) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& item : j) out.push_back(canonical_numbers(item));
    return out;
  }
  return j;
}

// A record: the input planes (float32), road and valid (uint8), then the CRC-32C of all those
// bytes (uint32, little-endian) at crc_offset, zero padding up to a multiple of kRecordAlign.
struct Layout {
  int channels = 0, height = 0, width = 0;
  std::size_t input_bytes = 0, road_offset = 0, valid_offset = 0, crc_offset = 0, record_bytes = 0;
  Layout(int c, int h, int w) : channels(c), height(h), width(w) {
    const std::size_t plane = static_cast<std::size_t>(h) * w;
    input_bytes = static_cast<std::size_t>(c) * plane * sizeof(float);
    road_offset = input_bytes;
    valid_offset = road_offset + plane;
    crc_offset = valid_offset + plane;
    record_bytes = (crc_offset + 4 + kRecordAlign - 1) / kRecordAlign * kRecordAlign;
  }
};

void store_crc(char* record, std::size_t crc_offset) {
  const uint32_t crc = crc32c(record, crc_offset);
  for (int b = 0; b < 4; ++b) record[crc_offset + b] = static_cast<char>((crc >> (8 * b)) & 0xFFu);
}

uint32_t stored_crc(const char* record, std::size_t crc_offset) {
  uint32_t crc = 0;
  for (int b = 0; b < 4; ++b) crc |= uint32_t(static_cast<unsigned char>(record[crc_offset + b])) << (8 * b);
  return crc;
}

std::string sample_id(const std::string& source, int copy) {
  if (copy == 0) return source;
  char suffix[16];
  std::snprintf(suffix, sizeof suffix, "_c%02d", copy);
  return source + suffix;
}

[[noreturn]] void sys_fail(const std::string& path, const std::string& what) {
  throw std::runtime_error(path + ": " + what + ": " + std::strerror(errno));
}

// `grid` is a second size the plane may have: the network's, for LiDAR maps made on it
// (data.lidar.resolution "network").
void require_plane(const Frame& f, const cv::Mat& m, int type, const std::string& name,
                   cv::Size grid = {}) {
  if (m.empty()) throw std::runtime_error("frame " + f.id + ": " + name + " is missing");
  if (m.type() != type)
    throw std::runtime_error("frame " + f.id + ": " + name + " has the wrong pixel type");
  if (m.size() != f.rgb.size() && m.size() != grid)
    throw std::runtime_error("frame " + f.id + ": " + name + " size differs from the rgb image" +
                             (grid.empty() ? std::string() : " and from the network's grid"));
}

// Normalised planes, road and valid of one (resized, augmented) frame packed into a record.
void pack_record(const Frame& f, const std::vector<std::string>& inputs, const FrameSource& source,
                 const Layout& layout, std::vector<char>& record) {
  record.assign(layout.record_bytes, 0);
  write_input_planes(f, inputs, source, layout.height, layout.width, reinterpret_cast<float*>(record.data()));
  cv::Mat road(layout.height, layout.width, CV_8U, record.data() + layout.road_offset);
  cv::Mat valid(layout.height, layout.width, CV_8U, record.data() + layout.valid_offset);
  f.road.copyTo(road);
  f.valid.copyTo(valid);
  store_crc(record.data(), layout.crc_offset);
}

void write_all_at(int fd, const char* data, std::size_t bytes, std::size_t offset,
                  const std::string& path) {
  std::size_t done = 0;
  while (done < bytes) {
    const ssize_t n = ::pwrite(fd, data + done, bytes - done, static_cast<off_t>(offset + done));
    if (n < 0) {
      if (errno == EINTR) continue;
      sys_fail(path, "write failed");
    }
    done += static_cast<std::size_t>(n);
  }
}

nlohmann::json augment_json(const AugmentOptions& a) {
  return {{"mode", a.mode},
          {"copies", a.copies},
          {"mirror", a.mirror},
          {"elastic_alpha", a.elastic_alpha},
          {"elastic_sigma", a.elastic_sigma},
          {"brightness", a.brightness},
          {"contrast", a.contrast}};
}

// dataset_stamp: source.fingerprint() at build time (empty without one), kept in index.json.
void build_cache(const DataOptions& options, const FrameSource& source, const std::string& dir,
                 const std::string& dataset_stamp) {
  check_data_options(options);
  const std::vector<std::string>& inputs = options.inputs;
  const int height = options.height, width = options.width;
  const AugmentOptions& augment = options.augment;
  const int64_t seed = options.split.seed;
  const Splits splits = make_splits(source.list_ids(), options.split);

  const int channels = input_channels(inputs);
  const Layout layout(channels, height, width);

  // Sample list: source frames in sorted id order, copies in order.
  std::vector<std::string> sources = splits.test;
  sources.insert(sources.end(), splits.trainval.begin(), splits.trainval.end());
  std::sort(sources.begin(), sources.end());
  const std::set<std::string> test_set(splits.test.begin(), splits.test.end());
  std::vector<SampleInfo> samples;
  std::vector<std::size_t> first_sample(sources.size());
  for (std::size_t f = 0; f < sources.size(); ++f) {
    first_sample[f] = samples.size();
    const bool is_test = test_set.count(sources[f]) > 0;
    const int copies = (is_test || augment.mode != "offline") ? 1 : augment.copies;
    for (int c = 0; c < copies; ++c)
      samples.push_back({sample_id(sources[f], c), sources[f], category_of(sources[f]), c, is_test});
  }
  // Draw every plan up front so a config error surfaces before any work.
  std::vector<AugmentPlan> plans(samples.size());
  for (std::size_t i = 0; i < samples.size(); ++i)
    plans[i] = offline_plan(augment, static_cast<uint64_t>(seed), samples[i].source, samples[i].copy);

  fs::create_directories(dir);
  fs::remove(fs::path(dir) / kIndexFile);  // from now on the folder is incomplete until the end
  const std::string samples_path = (fs::path(dir) / kSamplesFile).string();
  const std::string tmp_path = samples_path + ".tmp." + std::to_string(::getpid());
  const int fd = ::open(tmp_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) sys_fail(tmp_path, "cannot create file");
  const std::size_t total_bytes = layout.record_bytes * samples.size();
  std::vector<std::string> no_lidar(sources.size());  // Frame::lidar_warning of each source frame
  try {
    if (::ftruncate(fd, static_cast<off_t>(total_bytes)) != 0) sys_fail(tmp_path, "cannot size file");
    // Errors are kept per frame and the first by frame order is rethrown, so the message does not
    // depend on thread timing.
    std::vector<std::string> errors(sources.size());
    const int n_frames = static_cast<int>(sources.size());
    const LidarImageOptions grid = lidar_image_options(options);  // 0 x 0 unless "network"
    const cv::Size lidar_grid(grid.grid_width, grid.grid_height);
#pragma omp parallel for schedule(dynamic, 1) num_threads(nn::num_threads())
    for (int f = 0; f < n_frames; ++f) {
      try {
        const Frame full = source.load(sources[f]);
        no_lidar[f] = full.lidar_warning;
        require_plane(full, full.rgb, CV_8UC3, "rgb");
        require_plane(full, full.road, CV_8U, "road ground truth");
        require_plane(full, full.valid, CV_8U, "valid mask");
        for (const auto& m : inputs)
          if (m != "rgb") {
            if (!full.lidar.count(m)) throw std::runtime_error("frame " + full.id + ": no lidar map \"" + m + "\"");
            require_plane(full, full.lidar.at(m), CV_MAKETYPE(CV_32F, modality(m).channels), "lidar map " + m, lidar_grid);
          }
        const Frame small = resize_frame(full, height, width);
        std::vector<char> record;
        const std::size_t end = f + 1 < n_frames ? first_sample[f + 1] : samples.size();
        for (std::size_t i = first_sample[f]; i < end; ++i) {
          pack_record(apply_plan(small, plans[i], augment), inputs, source, layout, record);
          write_all_at(fd, record.data(), record.size(), i * layout.record_bytes, tmp_path);
        }
      } catch (const std::exception& e) {
        errors[f] = e.what();
      }
    }
    for (const auto& e : errors)
      if (!e.empty()) throw std::runtime_error(e);
    if (::fsync(fd) != 0) sys_fail(tmp_path, "fsync failed");
  } catch (...) {
    ::close(fd);
    ::unlink(tmp_path.c_str());
    throw;
  }
  if (::close(fd) != 0) sys_fail(tmp_path, "close failed");
  if (::rename(tmp_path.c_str(), samples_path.c_str()) != 0) sys_fail(samples_path, "rename failed");

  save_splits((fs::path(dir) / kSplitsFile).string(), splits);
  nlohmann::json index;
  index["format"] = kFormat;
  index["hash"] = cache_hash(options);
  index["key"] = cache_key(options);
  index["inputs"] = inputs;
  index["channels"] = channels;
  index["height"] = height;
  index["width"] = width;
  index["record_bytes"] = layout.record_bytes;
  index["road_offset"] = layout.road_offset;
  index["valid_offset"] = layout.valid_offset;
  index["checksum"] = "crc32c";
  index["crc_offset"] = layout.crc_offset;
  index["file_bytes"] = total_bytes;
  index["augment"] = augment_json(augment);
  index["dataset"] = dataset_stamp;
  nlohmann::json list = nlohmann::json::array();
  for (const auto& s : samples)
    list.push_back({{"id", s.id}, {"source", s.source}, {"category", s.category}, {"copy", s.copy},
                    {"test", s.test}});
  index["samples"] = list;
  // Frames that loaded with all-zero LiDAR maps (and a warning), so that a later --strict run
  // that reuses this cache refuses them as a fresh build would.
  nlohmann::json uncovered = nlohmann::json::array();
  for (std::size_t f = 0; f < sources.size(); ++f)
    if (!no_lidar[f].empty()) uncovered.push_back({{"id", sources[f]}, {"why", no_lidar[f]}});
  index["frames_without_lidar"] = uncovered;
  nn::write_file_atomic((fs::path(dir) / kIndexFile).string(), index.dump(1) + "\n");
}

}  // namespace

nlohmann::json cache_key(const DataOptions& options) {
  check_inputs(options.inputs);
  nlohmann::json key;
  key["root"] = fs::absolute(options.root).lexically_normal().string();
  std::string& root = key["root"].get_ref<std::string&>();
  while (root.size() > 1 && root.back() == '/') root.pop_back();
  key["inputs"] = options.inputs;
  const SplitOptions& split = options.split;
  key["height"] = options.height;
  key["width"] = options.width;
  key["seed"] = split.seed;
  key["max_frames"] = split.max_frames;
  key["test_frames"] = split.test_frames;
  key["folds"] = split.folds;
  key["val_fraction"] = split.val_fraction;
  key["augment"] = augment_json(options.augment);
  key["lidar"] = {{"adi_radius", options.lidar.adi_radius},
                  {"alt_clip_percentile", options.lidar.alt_clip_percentile}};
  // Only when set, so the caches of every config without the key keep their hash.
  if (options.lidar.resolution != "image") key["lidar"]["resolution"] = options.lidar.resolution;
  if (options.lidar.adi_scale != "linear") key["lidar"]["adi_scale"] = options.lidar.adi_scale;
  if (options.view != "perspective") key["view"] = options.view, key["bev"] = {{"cell_m", options.bev_cell_m}};
  // Numbers as doubles, as they were when the key was read from the JSON config (34 and 34.0
  // give the same key); the format stays an integer.
  key = canonical_numbers(key);
  key["format"] = kFormat;
  return key;
}

std::string cache_hash(const DataOptions& options) {
  return hex64(fnv1a64(cache_key(options).dump()));
}

std::string cache_dir_for(const DataOptions& options) {
  return (fs::path(options.cache_dir) / cache_hash(options)).string();
}

// ---------------------------------------------------------------------------------------------

struct CacheView::State {
  std::string dir;
  std::vector<std::string> inputs;
  int channels = 0, height = 0, width = 0;
  std::size_t record_bytes = 0, road_offset = 0, valid_offset = 0, file_bytes = 0;
  std::vector<SampleInfo> samples;
  Splits splits;
  AugmentOptions augment;
  std::vector<int> test;
  std::map<std::string, std::vector<int>> by_source;
  const char* data = nullptr;
  ~State() {
    if (data && file_bytes > 0) ::munmap(const_cast<char*>(data), file_bytes);
  }
};

namespace {

// Parses and checks index.json; nullopt-like via exception with a reason.
nlohmann::json read_index(const std::string& dir) {
  const std::string path = (fs::path(dir) / kIndexFile).string();
  if (!fs::exists(path))
    throw std::runtime_error(dir + ": not a complete cache (no " + kIndexFile +
                             "; a build was interrupted or never ran: run `roadfuse prepare`)");
  nlohmann::json index;
  try {
    index = nlohmann::json::parse(nn::read_file(path));
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": not valid JSON: " + e.what());
  }
  if (!index.is_object() || index.value("format", 0) != kFormat)
    throw std::runtime_error(path + ": key 'format': expected cache format " + std::to_string(kFormat));
  const std::string samples_path = (fs::path(dir) / kSamplesFile).string();
  std::error_code ec;
  const auto size = fs::file_size(samples_path, ec);
  if (ec || size != index.at("file_bytes").get<std::size_t>())
    throw std::runtime_error(samples_path + ": missing or its size differs from " + path);
  return index;
}

}  // namespace

namespace {

// Every record's CRC-32C against the one stored in it, before any sample is read: a cache with a
// flipped bit, a torn write or bytes edited in place is refused, naming the first bad record (in
// record order, whatever the thread count).
void verify_records(const char* data, std::size_t record_bytes, std::size_t crc_offset,
                    const std::vector<SampleInfo>& samples, const std::string& dir,
                    const std::string& samples_path) {
  const int n = static_cast<int>(samples.size());
  int first_bad = n;
#pragma omp parallel for schedule(static) reduction(min : first_bad) num_threads(nn::num_threads())
  for (int i = 0; i < n; ++i) {
    const char* record = data + static_cast<std::size_t>(i) * record_bytes;
    if (crc32c(record, crc_offset) != stored_crc(record, crc_offset)) first_bad = std::min(first_bad, i);
  }
  if (first_bad == n) return;
  char offset[32];
  std::snprintf(offset, sizeof offset, "%zu", static_cast<std::size_t>(first_bad) * record_bytes);
  throw std::runtime_error(samples_path + ": record " + std::to_string(first_bad) + " (sample " +
                           samples[static_cast<std::size_t>(first_bad)].id + ", bytes from " + offset +
                           ") fails its CRC-32C checksum: the cache is corrupted (a disk or copy "
                           "error, or the file was edited). Delete the folder " + dir +
                           " and run `roadfuse prepare CONFIG` (or the training command again) to rebuild it");
}

}  // namespace

bool CacheView::is_complete(const std::string& dir) {
  try {
    read_index(dir);
    return fs::exists(fs::path(dir) / kSplitsFile);
  } catch (const std::exception&) {
    return false;
  }
}

CacheView CacheView::open(const std::string& dir) {
  const nlohmann::json index = read_index(dir);
  const std::string index_path = (fs::path(dir) / kIndexFile).string();
  auto state = std::make_shared<State>();
  std::size_t crc_offset = 0;
  try {
    state->dir = dir;
    state->inputs = index.at("inputs").get<std::vector<std::string>>();
    state->channels = index.at("channels").get<int>();
    state->height = index.at("height").get<int>();
    state->width = index.at("width").get<int>();
    state->record_bytes = index.at("record_bytes").get<std::size_t>();
    state->road_offset = index.at("road_offset").get<std::size_t>();
    state->valid_offset = index.at("valid_offset").get<std::size_t>();
    state->file_bytes = index.at("file_bytes").get<std::size_t>();
    if (index.at("checksum").get<std::string>() != "crc32c")
      throw std::runtime_error(index_path + ": key 'checksum': expected \"crc32c\"");
    crc_offset = index.at("crc_offset").get<std::size_t>();
    const auto& a = index.at("augment");
    state->augment.mode = a.at("mode").get<std::string>();
    state->augment.copies = a.at("copies").get<int>();
    state->augment.mirror = a.at("mirror").get<bool>();
    state->augment.elastic_alpha = a.at("elastic_alpha").get<double>();
    state->augment.elastic_sigma = a.at("elastic_sigma").get<double>();
    state->augment.brightness = a.at("brightness").get<double>();
    state->augment.contrast = a.at("contrast").get<double>();
    for (const auto& s : index.at("samples")) {
      SampleInfo info{s.at("id").get<std::string>(), s.at("source").get<std::string>(),
                      s.at("category").get<std::string>(), s.at("copy").get<int>(),
                      s.at("test").get<bool>()};
      const int i = static_cast<int>(state->samples.size());
      state->by_source[info.source].push_back(i);
      if (info.test) state->test.push_back(i);
      state->samples.push_back(std::move(info));
    }
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(index_path + ": malformed cache index: " + e.what());
  }
  // The layout must be the one these inputs and sizes give, so that no record read leaves the
  // file and every plane is where the reader looks.
  if (state->channels != input_channels(state->inputs) || state->height <= 0 || state->width <= 0 ||
      state->height > kMaxSide || state->width > kMaxSide)
    throw std::runtime_error(index_path + ": malformed cache index: channels, height or width do not "
                             "fit its inputs");
  const Layout layout(state->channels, state->height, state->width);
  if (state->record_bytes != layout.record_bytes || state->road_offset != layout.road_offset ||
      state->valid_offset != layout.valid_offset || crc_offset != layout.crc_offset)
    throw std::runtime_error(index_path + ": malformed cache index: the record layout is not that of " +
                             std::to_string(state->channels) + " channel(s) of " +
                             std::to_string(state->height) + "x" + std::to_string(state->width));
  if (state->file_bytes / state->record_bytes != state->samples.size() ||
      state->file_bytes % state->record_bytes != 0)
    throw std::runtime_error(index_path + ": sample count and file size disagree");
  state->splits = load_splits((fs::path(dir) / kSplitsFile).string());

  const std::string samples_path = (fs::path(dir) / kSamplesFile).string();
  if (state->file_bytes > 0) {
    const int fd = ::open(samples_path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) sys_fail(samples_path, "cannot open for reading");
    void* p = ::mmap(nullptr, state->file_bytes, PROT_READ, MAP_SHARED, fd, 0);
    const int err = errno;
    ::close(fd);
    errno = err;
    if (p == MAP_FAILED) sys_fail(samples_path, "cannot map into memory");
    state->data = static_cast<const char*>(p);
  }
  verify_records(state->data, state->record_bytes, crc_offset, state->samples, dir, samples_path);
  CacheView view;
  view.state_ = std::move(state);
  return view;
}

const std::string& CacheView::dir() const { return state_->dir; }
int CacheView::size() const { return static_cast<int>(state_->samples.size()); }
int CacheView::channels() const { return state_->channels; }
int CacheView::height() const { return state_->height; }
int CacheView::width() const { return state_->width; }
const std::vector<std::string>& CacheView::inputs() const { return state_->inputs; }
std::size_t CacheView::record_bytes() const { return state_->record_bytes; }

const float* CacheView::input(int i) const {
  return reinterpret_cast<const float*>(state_->data + static_cast<std::size_t>(i) * state_->record_bytes);
}
const uint8_t* CacheView::road(int i) const {
  return reinterpret_cast<const uint8_t*>(state_->data + static_cast<std::size_t>(i) * state_->record_bytes +
                                          state_->road_offset);
}
const uint8_t* CacheView::valid(int i) const {
  return reinterpret_cast<const uint8_t*>(state_->data + static_cast<std::size_t>(i) * state_->record_bytes +
                                          state_->valid_offset);
}
const SampleInfo& CacheView::info(int i) const { return state_->samples.at(static_cast<std::size_t>(i)); }

const Splits& CacheView::splits() const { return state_->splits; }
const AugmentOptions& CacheView::augment() const { return state_->augment; }
int CacheView::num_folds() const { return static_cast<int>(state_->splits.folds.size()); }
const std::vector<int>& CacheView::test() const { return state_->test; }

std::vector<int> CacheView::samples_of(const std::vector<std::string>& sources) const {
  std::vector<int> out;
  for (const auto& s : sources) {
    const auto it = state_->by_source.find(s);
    if (it == state_->by_source.end())
      throw std::runtime_error(state_->dir + ": frame " + s + " of the splits has no samples");
    out.insert(out.end(), it->second.begin(), it->second.end());
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<int> CacheView::trainval() const { return samples_of(state_->splits.trainval); }
std::vector<int> CacheView::train() const { return samples_of(state_->splits.train); }
std::vector<int> CacheView::val() const { return samples_of(state_->splits.val); }
std::vector<int> CacheView::fold_train(int k) const { return samples_of(state_->splits.fold_train(k)); }
std::vector<int> CacheView::fold_val(int k) const {
  if (k < 0 || k >= num_folds())
    throw std::runtime_error("cache: fold " + std::to_string(k) + " out of range (have " +
                             std::to_string(num_folds()) + " folds)");
  return samples_of(state_->splits.folds[static_cast<std::size_t>(k)]);
}

std::vector<int> CacheView::originals(const std::vector<int>& indices) const {
  std::vector<int> out;
  for (int i : indices)
    if (info(i).copy == 0) out.push_back(i);
  return out;
}

Sample CacheView::augmented(int i, uint64_t epoch_seed) const {
  const std::size_t plane = static_cast<std::size_t>(height()) * width();
  Sample s;
  s.input.assign(input(i), input(i) + channels() * plane);
  s.road.assign(road(i), road(i) + plane);
  s.valid.assign(valid(i), valid(i) + plane);
  const SampleInfo& meta = info(i);
  if (state_->augment.mode != "online" || meta.test) return s;
  int rgb_first = -1, channel = 0;
  for (const auto& m : inputs()) {
    if (m == "rgb") rgb_first = channel;
    channel += data::modality(m).channels;
  }
  apply_plan_to_planes(online_plan(state_->augment, epoch_seed, meta.source), state_->augment,
                       s.input.data(), channels(), rgb_first, s.road.data(), s.valid.data(), height(),
                       width());
  return s;
}

namespace {

// An exclusive flock on <cache folder>.lock while a process checks and builds a cache, so that
// processes sharing the cache folder (the ranks of an MPI job, two runs side by side) never
// write one cache twice at once: the others wait (in the kernel, no CPU) and then find it built.
// The lock file stays; flock ends with the process, so a killed builder leaves no stale lock.
class BuildLock {
 public:
  explicit BuildLock(const std::string& path) {
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) sys_fail(path, "cannot create the cache's lock file");
    if (::flock(fd_, LOCK_EX | LOCK_NB) == 0) return;
    if (errno != EWOULDBLOCK) sys_fail(path, "cannot lock");
    std::fprintf(stderr, "data: another process is building the cache %s; waiting for it\n",
                 path.substr(0, path.size() - 5).c_str());
    while (::flock(fd_, LOCK_EX) != 0)
      if (errno != EINTR) sys_fail(path, "cannot lock");
  }
  ~BuildLock() { ::close(fd_); }
  BuildLock(const BuildLock&) = delete;
  BuildLock& operator=(const BuildLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace

CacheView prepare(const DataOptions& options, bool* built) {
  return prepare(options, kitti_frame_source(options), built);
}

CacheView prepare(const DataOptions& options, const FrameSource& source, bool* built) {
  const std::string dir = cache_dir_for(options);
  const std::string stamp = source.fingerprint ? source.fingerprint() : std::string();
  const auto usable = [&](bool say) {
    if (!CacheView::is_complete(dir)) return false;
    if (!source.fingerprint) return true;
    const std::string stored = read_index(dir).value("dataset", std::string());
    if (stored == stamp) return true;
    if (say)
      std::fprintf(stderr, "data: %s changed since the cache %s was built; rebuilding it\n",
                   options.root.c_str(), dir.c_str());
    return false;
  };
  bool build = !usable(true);
  if (build) {
    std::error_code ec;
    fs::create_directories(options.cache_dir, ec);
    const BuildLock lock(dir + ".lock");
    build = !usable(false);  // another process may have built it while we waited
    if (build) build_cache(options, source, dir, stamp);
  }
  if (built) *built = build;
  if (!build && options.strict && uses_lidar(options.inputs)) {
    const nlohmann::json index = read_index(dir);
    const auto it = index.find("frames_without_lidar");
    if (it != index.end() && it->is_array() && !it->empty())
      throw std::runtime_error(dir + "/" + kIndexFile + ": " + it->front().value("why", std::string()) +
                               " (an error with --strict; " + std::to_string(it->size()) +
                               " frame(s) of this cache have no LiDAR coverage)");
  }
  return CacheView::open(dir);
}

}  // namespace roadfuse::data
