#pragma once
// What the trainer reads: preprocessed samples at training resolution. The cache
// (data/cache.h) provides them for real runs; tests can provide them from memory.
#include <cstdint>
#include <string>
#include <vector>

namespace roadfuse::train {

class SampleSet {
 public:
  virtual ~SampleSet() = default;
  virtual int64_t size() const = 0;
  virtual int channels() const = 0;
  virtual int height() const = 0;
  virtual int width() const = 0;
  // Copies sample i's normalised input planes (channels x height x width floats) to `input`,
  // and its road and valid masks (height x width, 0/1) to `road` and `valid` as floats.
  // `epoch` >= 0 asks for the sample as training sees it in that epoch (online augmentation
  // draws from it); -1 asks for the sample as stored (evaluation).
  virtual void copy(int64_t i, int epoch, float* input, float* road, float* valid) const = 0;
  virtual std::string source_id(int64_t i) const = 0;  // the KITTI frame it came from
  virtual std::string category(int64_t i) const = 0;   // "um", "umm", "uu"
  // Whether sample i is its frame as recorded (copy 0), not an augmented copy of it.
  virtual bool is_original(int64_t) const { return true; }
};

// A view of some samples of a set, by index (a fold's training part, the test frames, ...).
struct Subset {
  const SampleSet* set = nullptr;
  std::vector<int64_t> indices;
  int64_t size() const { return static_cast<int64_t>(indices.size()); }
};

}  // namespace roadfuse::train
