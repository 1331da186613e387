// libFuzzer target: the training cache's reader (data/cache.h CacheView::open: the index, the
// splits and the CRC-32C checked records of samples.bin) on arbitrary folders.
//
// Input: INDEX NUL SPLITS NUL SAMPLES. INDEX becomes <dir>/index.json, SPLITS <dir>/splits.json
// and the rest, any bytes, <dir>/samples.bin (JSON text holds no NUL, so the first two split the
// input). A missing part is a missing file. Invariants on an accepted cache: every record lies in
// samples.bin and its checksum holds; every index list (test, train, val, folds, trainval) names
// samples that exist.
#include <exception>
#include <filesystem>
#include <string>

#include "data/cache.h"
#include "data/crc32c.h"
#include "tests/fuzz/fuzz_common.h"

using namespace roadfuse;

namespace {

void check_list(const data::CacheView& cache, const std::vector<int>& list) {
  for (const int i : list)
    if (i < 0 || i >= cache.size()) fuzz::invariant_failed("an index list names a sample out of range");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  const std::filesystem::path dir = fuzz::scratch_dir() / "cache";
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  std::filesystem::create_directories(dir);
  const size_t first = input.find('\0');
  fuzz::write_input("cache/index.json", input.substr(0, first));
  if (first != std::string_view::npos) {
    const std::string_view rest = input.substr(first + 1);
    const size_t second = rest.find('\0');
    fuzz::write_input("cache/splits.json", rest.substr(0, second));
    if (second != std::string_view::npos) fuzz::write_input("cache/samples.bin", rest.substr(second + 1));
  }
  (void)data::CacheView::is_complete(dir.string());
  data::CacheView cache;
  try {
    cache = data::CacheView::open(dir.string());
  } catch (const std::exception&) {
    return 0;  // rejected: expected
  }
  const std::size_t plane = static_cast<std::size_t>(cache.height()) * static_cast<std::size_t>(cache.width());
  const std::size_t crc_offset = static_cast<std::size_t>(cache.channels()) * plane * sizeof(float) + 2 * plane;
  if (crc_offset + 4 > cache.record_bytes()) fuzz::invariant_failed("a record is smaller than its planes");
  const std::size_t file_bytes = std::filesystem::file_size(dir / "samples.bin", ec);
  if (ec || file_bytes != cache.record_bytes() * static_cast<std::size_t>(cache.size()))
    fuzz::invariant_failed("accepted records do not fill samples.bin");
  for (int i = 0; i < cache.size(); ++i) {
    const char* record = reinterpret_cast<const char*>(cache.input(i));
    if (reinterpret_cast<const char*>(cache.road(i)) != record + cache.channels() * plane * sizeof(float) ||
        reinterpret_cast<const char*>(cache.valid(i)) != record + cache.channels() * plane * sizeof(float) + plane)
      fuzz::invariant_failed("road or valid is not where the layout puts it");
    uint32_t stored = 0;
    for (int b = 0; b < 4; ++b)
      stored |= uint32_t(static_cast<unsigned char>(record[crc_offset + b])) << (8 * b);
    if (data::crc32c(record, crc_offset) != stored) fuzz::invariant_failed("a record with a bad checksum was accepted");
    (void)cache.info(i);
  }
  try {
    check_list(cache, cache.test());
    check_list(cache, cache.trainval());
    check_list(cache, cache.train());
    check_list(cache, cache.val());
    for (int k = 0; k < cache.num_folds(); ++k) {
      check_list(cache, cache.fold_train(k));
      check_list(cache, cache.fold_val(k));
    }
  } catch (const std::exception&) {
    // A splits file naming a frame without samples is refused when the list is asked for.
  }
  return 0;
}
