#include <catch2/catch.hpp>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "nn/atomic_file.h"
#include "nn/checkpoint.h"
#include "nn/optim.h"
#include "nn/safetensors.h"
#include "tests/test_helpers.h"

using namespace roadfuse::nn;
namespace fs = std::filesystem;

namespace {

using roadfuse::test::ScratchDir;

bool same_bits(const Tensor& a, const Tensor& b) {
  return a.shape() == b.shape() &&
         (a.numel() == 0 || std::memcmp(a.data(), b.data(), sizeof(float) * a.numel()) == 0);
}

std::map<std::string, Tensor> sample_tensors() {
  std::map<std::string, Tensor> t;
  t["scalar"] = Tensor::scalar(-2.5f);
  t["enc.0.conv1.weight"] = Tensor::from_vector({1, 2, 2, 3}, {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12});
  t["enc.0.conv1.bias"] = Tensor::from_vector({3}, {0.5f, -0.0f, 1e-40f});  // -0 and a denormal
  t["bn.running_var"] = Tensor::from_vector(
      {2, 3}, {std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity(),
               std::numeric_limits<float>::quiet_NaN(), 3.25f, -7.0f, 1e30f});
  t["dec.up.weight"] = Tensor::from_vector({2, 1, 3}, {6, 5, 4, 3, 2, 1});
  t["empty"] = Tensor::zeros({0, 3});
  return t;
}

// A file image from a header text and raw data, with the 8-byte length written by hand.
std::string file_of(const std::string& header, const std::string& data = "") {
  std::string out(8, '\0');
  const uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) out[static_cast<std::size_t>(i)] = static_cast<char>((n >> (8 * i)) & 0xff);
  return out + header + data;
}

std::string floats(std::initializer_list<float> values) {
  std::string s;
  for (float v : values) s.append(reinterpret_cast<const char*>(&v), 4);
  return s;
}

void expect_rejected(const std::string& bytes, const std::string& message_part) {
  INFO("expected an error containing: " << message_part);
  REQUIRE_THROWS_AS(parse_safetensors(bytes, "bad.safetensors"), std::runtime_error);
  REQUIRE_THROWS_WITH(parse_safetensors(bytes, "bad.safetensors"),
                      Catch::StartsWith("bad.safetensors: ") && Catch::Contains(message_part));
}

class TinyNet : public Module {
 public:
  explicit TinyNet(int width = 3) {
    weight = register_parameter("conv.weight", Tensor::zeros({2, 1, width, width}));
    bias = register_parameter("conv.bias", Tensor::zeros({2}));
    running_mean = register_buffer("bn.running_mean", Tensor::zeros({2}));
    float v = 0.1f;
    for (float* p = weight.data(); p != weight.data() + weight.numel(); ++p) *p = (v += 0.37f);
    bias.data()[0] = -1.0f;
    running_mean.data()[1] = 4.0f;
  }
  Tensor weight, bias, running_mean;
};

// Synthetic gradients that change from step to step, so optimizer state matters.
void fake_step(Module& net, Optimizer& opt, int step) {
  opt.zero_grad();
  for (auto& [name, p] : net.named_parameters()) {
    float* g = p.grad();
    for (int64_t i = 0; i < p.numel(); ++i)
      g[i] = std::sin(0.7f * static_cast<float>(i + 1) + 0.3f * static_cast<float>(step));
  }
  opt.step();
}

}  // namespace

TEST_CASE("nn: safetensors round trip keeps names, shapes, bits and metadata", "[nn][safetensors]") {
  ScratchDir dir("st_roundtrip");
  const auto tensors = sample_tensors();
  const std::map<std::string, std::string> metadata = {
      {"config", R"({"model":{"base":16},"note":"quote \" and \\ backslash"})"},
      {"epoch", "12"},
      {"unicode", "straße \xe2\x86\x92 road"}};
  const std::string path = dir / "model.safetensors";
  save_safetensors(path, tensors, metadata);
  const SafetensorsFile file = load_safetensors(path);
  REQUIRE(file.metadata == metadata);
  REQUIRE(file.tensors.size() == tensors.size());
  for (const auto& [name, t] : tensors) {
    INFO(name);
    REQUIRE(file.tensors.count(name));
    REQUIRE(same_bits(file.tensors.at(name), t));
    REQUIRE(file.dtypes.at(name) == "F32");
  }
  REQUIRE(file.tensors.at("scalar").rank() == 0);
  REQUIRE(file.tensors.at("enc.0.conv1.weight").rank() == 4);
  // No metadata, no tensors: still a valid file.
  save_safetensors(path, {}, {});
  REQUIRE(load_safetensors(path).tensors.empty());
}

TEST_CASE("nn: safetensors layout checked byte by byte", "[nn][safetensors]") {
  const auto tensors = sample_tensors();
  const std::string bytes = serialize_safetensors(tensors, {{"format", "roadfuse-1"}});
  REQUIRE(bytes.size() >= 8);
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | static_cast<unsigned char>(bytes[static_cast<std::size_t>(i)]);
  REQUIRE(n % 8 == 0);  // header padded to a multiple of 8 with spaces, as the reference does
  REQUIRE(8 + n <= bytes.size());
  const std::string header_text = bytes.substr(8, n);
  REQUIRE(header_text.front() == '{');
  const auto last_brace = header_text.find_last_of('}');
  REQUIRE(header_text.find_first_not_of(' ', last_brace + 1) == std::string::npos);
  REQUIRE(n - (last_brace + 1) < 8);
  REQUIRE(header_text.rfind("{\"__metadata__\":", 0) == 0);  // metadata first, compact JSON

  const auto header = nlohmann::json::parse(header_text);
  REQUIRE(header["__metadata__"] == nlohmann::json{{"format", "roadfuse-1"}});
  REQUIRE(header.size() == tensors.size() + 1);
  const std::string data = bytes.substr(8 + n);
  uint64_t expected_begin = 0;
  std::size_t previous_position = 0;
  for (const auto& [name, t] : tensors) {  // std::map order = sorted names
    INFO(name);
    const auto& entry = header.at(name);
    REQUIRE(entry.size() == 3);
    REQUIRE(entry.at("dtype") == "F32");
    REQUIRE(entry.at("shape").get<Shape>() == t.shape());
    const auto offsets = entry.at("data_offsets").get<std::vector<uint64_t>>();
    REQUIRE(offsets.size() == 2);
    REQUIRE(offsets[0] == expected_begin);  // packed back to back in name order
    REQUIRE(offsets[1] - offsets[0] == static_cast<uint64_t>(t.numel()) * 4);
    for (int64_t i = 0; i < t.numel(); ++i) {
      float v;
      std::memcpy(&v, data.data() + offsets[0] + 4 * i, 4);
      uint32_t got, want;
      std::memcpy(&got, &v, 4);
      std::memcpy(&want, t.data() + i, 4);
      REQUIRE(got == want);
    }
    expected_begin = offsets[1];
    // The header text lists the tensors in sorted order too.
    const auto position = header_text.find("\"" + name + "\":");
    REQUIRE(position > previous_position);
    previous_position = position;
  }
  REQUIRE(expected_begin == data.size());
  // The same bytes, spelled out by hand for one tensor.
  const auto dec_begin = header["dec.up.weight"]["data_offsets"][0].get<std::size_t>();
  REQUIRE(data.substr(dec_begin, 24) == floats({6, 5, 4, 3, 2, 1}));
}

TEST_CASE("nn: safetensors rejects truncated files and bad header lengths", "[nn][safetensors]") {
  const std::string good = serialize_safetensors(sample_tensors(), {{"a", "b"}});
  REQUIRE_NOTHROW(parse_safetensors(good, "good"));
  expect_rejected("", "shorter than the 8-byte header length");
  expect_rejected(good.substr(0, 5), "shorter than the 8-byte header length");
  expect_rejected(good.substr(0, 40), "exceeds the 32 bytes after the length field");
  // Every truncation is an error, never a crash or a partial load.
  for (std::size_t length = 0; length < good.size(); ++length)
    REQUIRE_THROWS_AS(parse_safetensors(good.substr(0, length), "cut"), std::runtime_error);
  // Header length beyond the file, and absurdly large.
  std::string big = good;
  big[5] = 1;  // 2^40 + n
  expect_rejected(big, "exceeds the limit");
  std::string beyond = good;
  const uint64_t size = good.size();
  std::memcpy(beyond.data(), &size, 8);
  expect_rejected(beyond, "exceeds the");
  // Trailing bytes after the last tensor are a hole in the coverage.
  expect_rejected(good + "xxxx", "trailing bytes");
}

TEST_CASE("nn: safetensors rejects bad JSON, dtypes, shapes and offsets", "[nn][safetensors]") {
  const std::string data = floats({1, 2, 3, 4, 5, 6});
  auto entry = [](const std::string& dtype, const std::string& shape, const std::string& offsets) {
    return "{\"dtype\":\"" + dtype + "\",\"shape\":" + shape + ",\"data_offsets\":" + offsets + "}";
  };
  // A valid baseline built by hand, so each mutation below breaks exactly one thing.
  const std::string ok = "{\"a\":" + entry("F32", "[2]", "[0,8]") + ",\"b\":" + entry("F32", "[4]", "[8,24]") + "}";
  REQUIRE(parse_safetensors(file_of(ok, data), "ok").tensors.at("b").to_vector() ==
          std::vector<float>{3, 4, 5, 6});

  expect_rejected(file_of("{\"a\": [1, 2", data), "not valid JSON");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[2]", "[0,8]") + "}}", data), "not valid JSON");
  expect_rejected(file_of("[1,2,3]", data), "does not start with '{'");
  expect_rejected(file_of("{\"a\":\"\xff\xfe\"}", data), "not valid JSON");  // not UTF-8
  expect_rejected(file_of("{\"a\":" + entry("Q32", "[6]", "[0,24]") + "}", data),
                  "tensor 'a': unsupported dtype 'Q32'");
  expect_rejected(file_of("{\"a\":" + entry("F8_E4M3", "[24]", "[0,24]") + "}", data),
                  "unsupported dtype 'F8_E4M3'");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[5]", "[0,24]") + "}", data),
                  "tensor 'a': shape [5] of F32 needs 20 bytes, but data_offsets span 24");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[2,3]", "[0,20]") + "}", data), "needs 24 bytes");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[4294967296,4294967296,16]", "[0,24]") + "}", data),
                  "more bytes than the file has");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[1,1,1,1,6]", "[0,24]") + "}", data), "rank 5");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[-6]", "[0,24]") + "}", data), "non-negative integer");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[6.0]", "[0,24]") + "}", data), "non-negative integer");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[6]", "[0,28]") + "}", data), "out of range");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[2]", "[16,8]") + "}", data), "begin is after end");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[6]", "[0]") + "}", data), "expected [begin, end]");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[4]", "[0,16]") + ",\"b\":" + entry("F32", "[4]", "[8,24]") + "}", data),
                  "overlap tensor 'a'");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[2]", "[0,8]") + ",\"b\":" + entry("F32", "[2]", "[16,24]") + "}", data),
                  "hole");
  expect_rejected(file_of("{\"a\":" + entry("F32", "[6]", "[0,24]") + ",\"a\":" + entry("F32", "[6]", "[0,24]") + "}", data),
                  "duplicate key 'a'");
  expect_rejected(file_of("{\"a\":{\"dtype\":\"F32\",\"dtype\":\"F32\",\"shape\":[6],\"data_offsets\":[0,24]}}", data),
                  "duplicate key 'dtype'");
  expect_rejected(file_of("{\"a\":[1,2]}", data), "tensor 'a': expected an object");
  expect_rejected(file_of("{\"a\":{\"dtype\":\"F32\",\"shape\":[6]}}", data), "missing field 'data_offsets'");
  expect_rejected(file_of("{\"a\":{\"dtype\":\"F32\",\"shape\":[6],\"data_offsets\":[0,24],\"x\":1}}", data),
                  "unknown field 'x'");
  expect_rejected(file_of("{\"__metadata__\":{\"epoch\":3}}", ""), "__metadata__ key 'epoch': expected a string");
  expect_rejected(file_of("{\"__metadata__\":[]}", ""), "__metadata__: expected an object");
}

TEST_CASE("nn: safetensors never crashes on corrupted bytes", "[nn][safetensors]") {
  const std::string good = serialize_safetensors(
      {{"w", Tensor::from_vector({2, 2}, {1, 2, 3, 4})}, {"b", Tensor::scalar(5)}}, {{"k", "v"}});
  int rejected = 0;
  for (std::size_t i = 0; i < good.size(); ++i)
    for (unsigned char value : {0x00, 0x22, 0x7b, 0x39, 0xff}) {
      std::string bad = good;
      bad[i] = static_cast<char>(value);
      try {
        parse_safetensors(bad, "fuzz");
      } catch (const std::runtime_error&) {
        ++rejected;
      }
    }
  REQUIRE(rejected > 0);
}

TEST_CASE("nn: safetensors converts other dtypes to float32", "[nn][safetensors]") {
  std::string data;
  for (double v : {1.5, -2.25}) data.append(reinterpret_cast<const char*>(&v), 8);        // F64
  for (uint16_t v : {uint16_t{0x3c00}, uint16_t{0xc100}, uint16_t{0x0001}})                // F16 1, -2.5, 2^-24
    data.append(reinterpret_cast<const char*>(&v), 2);
  for (uint16_t v : {uint16_t{0x3fc0}, uint16_t{0xc020}}) data.append(reinterpret_cast<const char*>(&v), 2);  // BF16
  for (int64_t v : {int64_t{7}, int64_t{-3}}) data.append(reinterpret_cast<const char*>(&v), 8);  // I64
  const std::string header =
      R"({"d":{"dtype":"F64","shape":[2],"data_offsets":[0,16]},)"
      R"("h":{"dtype":"F16","shape":[3],"data_offsets":[16,22]},)"
      R"("b":{"dtype":"BF16","shape":[2],"data_offsets":[22,26]},)"
      R"("i":{"dtype":"I64","shape":[2],"data_offsets":[26,42]}})";
  const auto file = parse_safetensors(file_of(header, data), "mixed");
  REQUIRE(file.tensors.at("d").to_vector() == std::vector<float>{1.5f, -2.25f});
  REQUIRE(file.tensors.at("h").to_vector() == std::vector<float>{1.0f, -2.5f, std::ldexp(1.0f, -24)});
  REQUIRE(file.tensors.at("b").to_vector() == std::vector<float>{1.5f, -2.5f});
  REQUIRE(file.tensors.at("i").to_vector() == std::vector<float>{7.0f, -3.0f});
  REQUIRE(file.dtypes.at("h") == "F16");
  // An integer float32 cannot hold exactly is refused rather than rounded.
  const int64_t huge = (int64_t{1} << 24) + 1;
  expect_rejected(file_of(R"({"i":{"dtype":"I64","shape":[1],"data_offsets":[0,8]}})",
                          std::string(reinterpret_cast<const char*>(&huge), 8)),
                  "cannot hold exactly");
}

TEST_CASE("nn: safetensors saves atomically and names the path on failure", "[nn][safetensors]") {
  ScratchDir dir("st_atomic");
  const std::string path = dir / "keep.safetensors";
  save_safetensors(path, {{"w", Tensor::ones({2})}}, {{"v", "1"}});
  const std::string before = read_file(path);
  // A save that fails (an undefined tensor) leaves the previous file as it was.
  REQUIRE_THROWS_WITH(save_safetensors(path, {{"w", Tensor()}}, {}),
                      Catch::Contains(path) && Catch::Contains("undefined"));
  REQUIRE(read_file(path) == before);
  REQUIRE_THROWS_WITH(save_safetensors(path, {{"__metadata__", Tensor::ones({1})}}, {}),
                      Catch::Contains("reserved"));
  REQUIRE(read_file(path) == before);
  // A folder that does not exist.
  const std::string missing = dir / "no/such/dir/x.safetensors";
  REQUIRE_THROWS_WITH(save_safetensors(missing, {{"w", Tensor::ones({2})}}, {}),
                      Catch::Contains(dir / "no/such/dir/x.safetensors"));
  REQUIRE_FALSE(fs::exists(dir / "no"));
  // No temp files are left behind.
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir.path)) files += e.is_regular_file();
  REQUIRE(files == 1);
  REQUIRE_THROWS_WITH(load_safetensors(dir / "absent.safetensors"), Catch::Contains("absent.safetensors"));
}

TEST_CASE("nn: checkpoints restore model and optimizer for a bit-exact resume",
          "[nn][safetensors][checkpoint]") {
  ScratchDir dir("ckpt_resume");
  const nlohmann::json config = {{"model", {{"base", 16}, {"topology", "early"}}}, {"train", {{"lr", 1e-3}}}};
  TinyNet net;
  Adam opt(net.named_parameters(), {.lr = 0.01, .weight_decay = 0.01});
  for (int s = 0; s < 3; ++s) fake_step(net, opt, s);
  opt.set_lr(0.005);
  const auto paths = checkpoint_paths(dir.path.string(), "last");
  REQUIRE(paths.model == dir / "last.safetensors");
  REQUIRE(paths.optimizer == dir / "last.optim.safetensors");
  REQUIRE(checkpoint_paths_for(paths.model).optimizer == paths.optimizer);
  save_checkpoint(paths, net, &opt, config, 2, 3, {{"rng", "12345 678"}});

  const CheckpointInfo info = read_checkpoint_info(paths.model);
  REQUIRE(info.config == config);
  REQUIRE(info.epoch == 2);
  REQUIRE(info.step == 3);
  REQUIRE(info.metadata.at("format") == "roadfuse-1");
  REQUIRE(info.metadata.at("rng") == "12345 678");
  // The model file holds exactly the state_dict under PyTorch names.
  const auto raw = load_safetensors(paths.model);
  REQUIRE(raw.tensors.size() == 3);
  REQUIRE(same_bits(raw.tensors.at("conv.weight"), net.weight));
  REQUIRE(same_bits(raw.tensors.at("bn.running_mean"), net.running_mean));

  // Continue the original for two steps; a resumed copy must land on the same bits.
  for (int s = 3; s < 5; ++s) fake_step(net, opt, s);
  TinyNet resumed;
  Adam resumed_opt(resumed.named_parameters(), {.lr = 0.01, .weight_decay = 0.01});
  const CheckpointInfo loaded = load_checkpoint(paths, resumed, &resumed_opt);
  REQUIRE(loaded.optimizer_metadata.at("rng") == "12345 678");
  REQUIRE(resumed_opt.lr() == 0.005);
  REQUIRE(resumed_opt.steps() == 3);
  REQUIRE(same_bits(resumed.running_mean, raw.tensors.at("bn.running_mean")));
  for (int s = 3; s < 5; ++s) fake_step(resumed, resumed_opt, s);
  REQUIRE(same_bits(resumed.weight, net.weight));
  REQUIRE(same_bits(resumed.bias, net.bias));
  // Without the optimizer state the continuation differs: the state is what makes it exact.
  TinyNet model_only;
  Adam fresh_opt(model_only.named_parameters(), {.lr = 0.005, .weight_decay = 0.01});
  load_checkpoint(paths, model_only);
  for (int s = 3; s < 5; ++s) fake_step(model_only, fresh_opt, s);
  REQUIRE_FALSE(same_bits(model_only.weight, net.weight));
}

TEST_CASE("nn: checkpoint loading rejects mismatches and changes nothing", "[nn][safetensors][checkpoint]") {
  ScratchDir dir("ckpt_reject");
  TinyNet net;
  SGD sgd(net.named_parameters(), {.lr = 0.1, .momentum = 0.9});
  fake_step(net, sgd, 0);
  const auto paths = checkpoint_paths(dir.path.string(), "best");
  save_checkpoint(paths, net, &sgd, nlohmann::json::object(), 1, 10);

  // Mis-shaped model: the error names the file and the tensor; the target is untouched.
  TinyNet wider(5);
  const auto before = wider.weight.to_vector();
  REQUIRE_THROWS_WITH(load_checkpoint(paths, wider),
                      Catch::Contains(paths.model) && Catch::Contains("shape mismatch: conv.weight"));
  REQUIRE(wider.weight.to_vector() == before);

  // Missing and extra tensors.
  save_safetensors(dir / "partial.safetensors", {{"conv.weight", net.weight}, {"extra.bias", net.bias}},
                   {{"format", "roadfuse-1"}, {"config", "{}"}, {"epoch", "0"}, {"step", "0"}});
  TinyNet target;
  REQUIRE_THROWS_WITH(load_checkpoint(checkpoint_paths(dir.path.string(), "partial"), target),
                      Catch::Contains("missing: conv.bias") && Catch::Contains("missing: bn.running_mean") &&
                          Catch::Contains("unexpected: extra.bias"));

  // The wrong optimizer kind, refused before the model is touched.
  TinyNet other;
  const auto other_before = other.weight.to_vector();
  Adam adam(other.named_parameters(), {});
  REQUIRE_THROWS_WITH(load_checkpoint(paths, other, &adam),
                      Catch::Contains(paths.optimizer) && Catch::Contains("holds sgd state"));
  REQUIRE(other.weight.to_vector() == other_before);

  // Halves of two different saves (as after a crash between the two writes).
  const auto stale = checkpoint_paths(dir.path.string(), "stale");
  save_checkpoint(stale, net, &sgd, nlohmann::json::object(), 1, 10);
  save_checkpoint(stale, net, nullptr, nlohmann::json::object(), 2, 20);
  SGD sgd2(other.named_parameters(), {.lr = 0.1, .momentum = 0.9});
  REQUIRE_THROWS_WITH(load_checkpoint(stale, other, &sgd2),
                      Catch::Contains("epoch 1 step 10") && Catch::Contains("epoch 2 step 20"));

  // Not one of our checkpoints, and reserved extra keys.
  save_safetensors(dir / "foreign.safetensors", net.state_dict(), {});
  REQUIRE_THROWS_WITH(read_checkpoint_info(dir / "foreign.safetensors"),
                      Catch::Contains("missing key 'format'"));
  REQUIRE_THROWS_WITH(save_checkpoint(paths, net, &sgd, {}, 1, 1, {{"epoch", "x"}}),
                      Catch::Contains("reserved"));
}

TEST_CASE("nn: a step-tagged pair commits with its model file; a half-written pair never replaces it",
          "[nn][safetensors][checkpoint]") {
  ScratchDir dir("ckpt_pair");
  ScratchDir elsewhere("ckpt_pair_other");
  TinyNet net;
  Adam opt(net.named_parameters(), {.lr = 0.01});
  fake_step(net, opt, 0);
  const std::string model = dir / "last.safetensors";
  const CheckpointPaths at3 = checkpoint_paths_at_step(model, 3);
  REQUIRE(at3.model == model);
  REQUIRE(at3.optimizer == dir / "last.optim.step3.safetensors");
  save_checkpoint(at3, net, &opt, nlohmann::json::object(), 1, 3);
  REQUIRE(committed_checkpoint_paths(model).optimizer == at3.optimizer);
  const auto committed_weight = net.weight.to_vector();

  // The next save's optimizer file alone (a kill before the model file's rename): the model
  // file still names the step-3 file, and loading follows it.
  fake_step(net, opt, 1);
  const CheckpointPaths at5 = checkpoint_paths_at_step(elsewhere / "last.safetensors", 5);
  save_checkpoint(at5, net, &opt, nlohmann::json::object(), 2, 5);
  fs::copy_file(at5.optimizer, dir / "last.optim.step5.safetensors");
  TinyNet resumed;
  Adam resumed_opt(resumed.named_parameters(), {.lr = 0.01});
  const CheckpointInfo info = load_committed_checkpoint(model, resumed, &resumed_opt);
  REQUIRE(info.step == 3);
  REQUIRE(resumed_opt.steps() == 1);
  REQUIRE(resumed.weight.to_vector() == committed_weight);
  // The legacy companion name is not this model file's optimizer file.
  REQUIRE_THROWS_WITH(load_checkpoint(checkpoint_paths_for(model), resumed, &resumed_opt),
                      Catch::Contains("its optimizer state is in last.optim.step3.safetensors"));

  // Committing step 5, then clearing the others (a legacy file too); unrelated files stay.
  save_safetensors(dir / "last.optim.safetensors", {}, {});
  save_safetensors(dir / "best.optim.step1.safetensors", {}, {});
  save_safetensors(dir / "last.optim.stepx.safetensors", {}, {});
  save_checkpoint(checkpoint_paths_at_step(model, 5), net, &opt, nlohmann::json::object(), 2, 5);
  remove_uncommitted_optimizer_files(committed_checkpoint_paths(model));
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir.path)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  REQUIRE(names == std::vector<std::string>{"best.optim.step1.safetensors", "last.optim.step5.safetensors",
                                            "last.optim.stepx.safetensors", "last.safetensors"});
  REQUIRE(load_committed_checkpoint(model, resumed, &resumed_opt).step == 5);
}

TEST_CASE("nn: checkpoints with NaN or infinite values are neither written nor loaded",
          "[nn][safetensors][checkpoint]") {
  ScratchDir dir("ckpt_nonfinite");
  TinyNet net;
  SGD sgd(net.named_parameters(), {.lr = 0.1, .momentum = 0.9});
  fake_step(net, sgd, 0);
  const auto paths = checkpoint_paths(dir.path.string(), "last");
  save_checkpoint(paths, net, &sgd, nlohmann::json::object(), 1, 1);
  const std::string good_model = read_file(paths.model), good_optim = read_file(paths.optimizer);

  // Written: refused before either file changes, naming the file and the tensor.
  net.running_mean.data()[1] = std::numeric_limits<float>::quiet_NaN();
  REQUIRE_THROWS_WITH(save_checkpoint(paths, net, &sgd, nlohmann::json::object(), 2, 2),
                      Catch::Contains(paths.model) && Catch::Contains("refusing to write") &&
                          Catch::Contains("'bn.running_mean' holds NaN at index 1"));
  REQUIRE(read_file(paths.model) == good_model);
  REQUIRE(read_file(paths.optimizer) == good_optim);
  net.running_mean.data()[1] = 4.0f;
  std::map<std::string, Tensor> state;
  for (auto& [name, t] : sgd.state()) state.emplace(name, t);  // clones
  state.begin()->second.data()[0] = -std::numeric_limits<float>::infinity();
  sgd.load_state(state);
  REQUIRE_THROWS_WITH(save_checkpoint(paths, net, &sgd, nlohmann::json::object(), 2, 2),
                      Catch::Contains(paths.optimizer) && Catch::Contains("holds -inf at index 0"));
  REQUIRE(read_file(paths.model) == good_model);

  // Loaded: a NaN poked into a saved file is refused, naming the file and the tensor.
  SafetensorsFile file = load_safetensors(paths.model);
  file.tensors.at("conv.weight").data()[4] = std::numeric_limits<float>::quiet_NaN();
  save_safetensors(paths.model, file.tensors, file.metadata);
  TinyNet target;
  const auto before = target.weight.to_vector();
  REQUIRE_THROWS_WITH(load_checkpoint(paths, target),
                      Catch::Contains(paths.model) && Catch::Contains("refusing to load") &&
                          Catch::Contains("'conv.weight' holds NaN at index 4"));
  REQUIRE(target.weight.to_vector() == before);
}

TEST_CASE("nn: the temp files of killed writes are removed: dead pids and our names only",
          "[nn][atomic]") {
  ScratchDir dir("stale_tmp");
  // A pid that is not running: above the kernel's pid_max (at most 2^22).
  const std::string dead = std::to_string((1 << 22) + 7), alive = std::to_string(::getpid());
  for (const std::string& name : std::vector<std::string>{"last.safetensors.tmp." + dead, "metrics.csv.tmp." + dead, "notes.txt.tmp." + dead,
        "last.safetensors.tmp." + alive, "last.safetensors.tmp.x1", "last.safetensors"})
    std::ofstream(dir / name) << "x";
  const auto ours = [](const std::string& name) { return name != "notes.txt"; };
  REQUIRE(remove_stale_temp_files(dir.path.string(), ours) == 2);
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir.path)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  REQUIRE(names == std::vector<std::string>{"last.safetensors", "last.safetensors.tmp." + alive,
                                            "last.safetensors.tmp.x1", "notes.txt.tmp." + dead});
  REQUIRE(remove_stale_temp_files(dir / "missing", ours) == 0);
}
