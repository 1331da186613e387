#pragma once
// A fingerprint of the samples a run trained and was scored on, for its provenance record
// (eval/provenance.h): 16 hex digits of FNV-1a 64 over the cache's index.json and splits.json
// (data/cache.h), parsed and dumped canonically. It covers the samples' layout and order (ids,
// source frames, categories, copies, test flags), the data keys that make them (the cache key),
// the augmentation and the dataset's file stamp; it leaves out where the data lives (the cache
// key's root and the folder hash made from it), so the same dataset moved gives the same value.
#include <string>

#include "data/options.h"

namespace roadfuse::data {

// Of a complete cache folder; throws naming the file when index.json or splits.json is missing
// or no JSON.
std::string dataset_fingerprint(const std::string& cache_dir);
// Of the cache a data config trains from (cache_dir_for(options)), which must exist.
std::string dataset_fingerprint(const DataOptions& options);

}  // namespace roadfuse::data
