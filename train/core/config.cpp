#include "train/core/config.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <limits>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>
#include <type_traits>

#include "data/corruptions.h"
#include "data/modality.h"
#include "nn/atomic_file.h"

namespace roadfuse::train {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

// --- the schema: one tree, holding types, allowed values and where each value goes ---
//
// Each leaf is bound to the field of RunConfig it fills: its default is that field's value in a
// default-constructed RunConfig, and to_run_config() stores the checked JSON value there. So an
// option is one struct field (with its default) plus one entry here.

enum class Kind { Object, String, Int, Number, Bool, StringArray, IntArray, NumberPair };

struct NamedField;

struct Field {
  Kind kind = Kind::Object;
  json default_value;
  std::vector<std::string> choices;  // allowed strings (String, StringArray elements)
  std::string choice_noun = "modality";  // what a StringArray element is, in errors
  std::optional<double> min, max;    // inclusive bounds
  bool min_exclusive = false;
  bool max_exclusive = false;
  // Not std::pair<std::string, Field>: clang 14 with libstdc++ rejects that recursive pair (its
  // conditionally explicit default constructor asks about Field while Field is incomplete).
  std::vector<NamedField> children;  // Object only, in documented order
  std::function<void(RunConfig&, const json&)> assign;  // leaves: stores a checked value

  const Field* child(const std::string& name) const;
};

struct NamedField {
  std::string key;
  Field field;
};

const Field* Field::child(const std::string& name) const {
  for (const auto& [key, field] : children)
    if (key == name) return &field;
  return nullptr;
}

// Every integer is read into a 32-bit int (or a seed), so one without a smaller bound is bounded
// by INT32_MAX: a value that would wrap when narrowed is an error, not a different number.
constexpr double kIntMax = std::numeric_limits<int32_t>::max();

const RunConfig& defaults() {
  static const RunConfig d;
  return d;
}

// A leaf bound to the field `at` returns (`at` is a captureless lambda RunConfig& -> T&).
template <class Access>
Field bound(Kind kind, Access at) {
  using T = std::remove_reference_t<decltype(at(std::declval<RunConfig&>()))>;
  Field f;
  f.kind = kind;
  RunConfig d = defaults();
  f.default_value = at(d);
  f.assign = [at](RunConfig& r, const json& v) { at(r) = v.get<T>(); };
  return f;
}

// The field a leaf fills, e.g. AT(data.height).
#define AT(member) [](RunConfig& r) -> auto& { return r.member; }

Field object(std::vector<NamedField> children) {
  Field f;
  f.kind = Kind::Object;
  f.children = std::move(children);
  return f;
}
template <class Access>
Field string_field(Access at, std::vector<std::string> choices = {}) {
  Field f = bound(Kind::String, at);
  f.choices = std::move(choices);
  return f;
}
template <class Access>
Field int_field(Access at, std::optional<double> min = {}, std::optional<double> max = {}) {
  Field f = bound(Kind::Int, at);
  f.min = min;
  f.max = max;
  return f;
}
template <class Access>
Field number_field(Access at, std::optional<double> min = {}, std::optional<double> max = {},
                   bool min_exclusive = false, bool max_exclusive = false) {
  Field f = bound(Kind::Number, at);
  f.min = min;
  f.max = max;
  f.min_exclusive = min_exclusive;
  f.max_exclusive = max_exclusive;
  return f;
}
template <class Access>
Field bool_field(Access at) {
  return bound(Kind::Bool, at);
}

const Field& schema() {
  static const Field root = [] {
    Field inputs = bound(Kind::StringArray, AT(data.inputs));
    inputs.choices = data::modality_names();

    Field corruptions = bound(Kind::StringArray, AT(data.augment.corruptions));
    corruptions.choices = data::plane_corruption_names();
    corruptions.choice_noun = "corruption (of those that act on cached planes)";

    Field routing = bound(Kind::IntArray, AT(model.skip_routing));

    Field betas;
    betas.kind = Kind::NumberPair;
    betas.default_value = json::array({defaults().train.optimizer.beta1, defaults().train.optimizer.beta2});
    betas.min = 0.0;
    betas.max = 1.0;
    betas.max_exclusive = true;
    betas.assign = [](RunConfig& r, const json& v) {
      r.train.optimizer.beta1 = v.at(0).get<double>();
      r.train.optimizer.beta2 = v.at(1).get<double>();
    };

    Field padding;
    padding.kind = Kind::String;
    padding.choices = fusion::padding_names();
    for (const auto& name : padding.choices)
      if (fusion::padding_mode(name) == defaults().model.padding) padding.default_value = name;
    padding.assign = [](RunConfig& r, const json& v) {
      r.model.padding = fusion::padding_mode(v.get<std::string>());
    };

    Field data = object({
        {"root", string_field(AT(data.root))},
        {"inputs", inputs},
        {"height", int_field(AT(data.height), 1, 8192)},
        {"width", int_field(AT(data.width), 1, 8192)},
        {"cache_dir", string_field(AT(data.cache_dir))},
        {"seed", int_field(AT(data.split.seed), 0)},
        {"test_frames", int_field(AT(data.split.test_frames), 0)},
        {"folds", int_field(AT(data.split.folds), 2, 100)},
        {"val_fraction", number_field(AT(data.split.val_fraction), 0.0, 1.0, true, true)},
        {"max_frames", int_field(AT(data.split.max_frames), 0)},
        {"augment", object({
                        {"mode", string_field(AT(data.augment.mode), {"offline", "online", "none"})},
                        {"copies", int_field(AT(data.augment.copies), 1, 1000)},
                        {"mirror", bool_field(AT(data.augment.mirror))},
                        {"elastic_alpha", number_field(AT(data.augment.elastic_alpha), 0.0)},
                        {"elastic_sigma", number_field(AT(data.augment.elastic_sigma), 0.0, {}, true)},
                        {"brightness", number_field(AT(data.augment.brightness), 0.0, 1.0)},
                        {"contrast", number_field(AT(data.augment.contrast), 0.0, 1.0, false, true)},
                        {"corruptions", corruptions},
                        {"corruption_probability", number_field(AT(data.augment.corruption_probability), 0.0, 1.0)},
                        {"modality_dropout", number_field(AT(data.augment.modality_dropout), 0.0, 1.0)},
                    })},
        {"lidar", object({
                      {"adi_radius", int_field(AT(data.lidar.adi_radius), 1, 64)},
                      {"alt_clip_percentile",
                       number_field(AT(data.lidar.alt_clip_percentile), 0.0, 100.0, false, true)},
                      {"resolution", string_field(AT(data.lidar.resolution), {"image", "network"})},
                      {"adi_scale", string_field(AT(data.lidar.adi_scale), {"linear", "log"})},
                  })},
        {"view", string_field(AT(data.view), {"perspective", "bev"})},
        {"bev", object({
                    {"cell_m", number_field(AT(data.bev_cell_m), 0.0, 2.0, true, false)},
                })},
    });
    Field model = object({
        {"topology", string_field(AT(model.topology), fusion::topology_names())},
        {"depth", int_field(AT(model.depth), 1, 6)},
        {"base", int_field(AT(model.base), 1, 512)},
        {"batch_norm", bool_field(AT(model.batch_norm))},
        {"sync_bn", bool_field(AT(model.sync_bn))},
        {"dropout", number_field(AT(model.dropout), 0.0, 1.0, false, true)},
        {"padding", padding},
        {"skip_routing", routing},
        {"share_weights", bool_field(AT(model.share_weights))},
        {"attention", object({
                          {"channel", bool_field(AT(model.attention.channel))},
                          {"spatial", bool_field(AT(model.attention.spatial))},
                          {"reduction", int_field(AT(model.attention.reduction), 1, 1024)},
                      })},
    });
    Field train = object({
        {"epochs", int_field(AT(train.epochs), 1)},
        {"batch", int_field(AT(train.batch), 1, 4096)},
        {"optimizer", string_field(AT(train.optimizer.kind), {"adam", "adamw", "sgd"})},
        {"lr", number_field(AT(train.optimizer.lr), 0.0, {}, true)},
        {"weight_decay", number_field(AT(train.optimizer.weight_decay), 0.0)},
        {"momentum", number_field(AT(train.optimizer.momentum), 0.0, 1.0, false, true)},
        {"nesterov", bool_field(AT(train.optimizer.nesterov))},
        {"betas", betas},
        {"eps", number_field(AT(train.optimizer.eps), 0.0, {}, true)},
        {"schedule", string_field(AT(train.schedule.kind), {"constant", "step", "cosine", "poly"})},
        {"step_size", int_field(AT(train.schedule.step_size), 1)},
        {"gamma", number_field(AT(train.schedule.gamma), 0.0, {}, true)},
        {"power", number_field(AT(train.schedule.power), 0.0)},
        {"loss", string_field(AT(train.loss.kind), {"bce", "dice", "bce_dice"})},
        {"pos_weight", number_field(AT(train.loss.pos_weight), 0.0, {}, true)},
        {"early_stopping", int_field(AT(train.early_stopping), 0)},
        {"threads", int_field(AT(train.threads), 0, 1024)},
        {"seed", int_field(AT(train.seed), 0)},
        {"log_every", int_field(AT(train.log_every), 1)},
        {"head_bias", string_field(AT(train.head_bias), {"prior", "init"})},
        {"precision", string_field(AT(train.precision), {"fp32", "bf16"})},
        {"conv_algorithm", string_field(AT(train.conv_algorithm), {"direct", "winograd", "auto"})},
        {"tensorboard", bool_field(AT(train.tensorboard))},
    });
    Field eval = object({
        {"bev", bool_field(AT(eval.bev))},
        {"pictures", int_field(AT(eval.pictures), 0)},
    });
    return object({{"data", data}, {"model", model}, {"train", train}, {"eval", eval}});
  }();
  return root;
}

#undef AT

json defaults_of(const Field& field) {
  if (field.kind != Kind::Object) return field.default_value;
  json out = json::object();
  for (const auto& [key, child] : field.children) out[key] = defaults_of(child);
  return out;
}

void collect_paths(const Field& field, const std::string& prefix, std::vector<std::string>& out) {
  for (const auto& [key, child] : field.children) {
    std::string path = prefix.empty() ? key : prefix + "." + key;
    out.push_back(path);
    if (child.kind == Kind::Object) collect_paths(child, path, out);
  }
}

std::string join(const std::vector<std::string>& items, const std::string& separator) {
  std::string out;
  for (std::size_t i = 0; i < items.size(); ++i) out += (i ? separator : "") + items[i];
  return out;
}

std::string quoted_list(const std::vector<std::string>& items) {
  std::vector<std::string> q;
  for (const auto& s : items) q.push_back("\"" + s + "\"");
  return join(q, ", ");
}

// The closest candidate within a small edit distance, or "".
std::string closest(const std::string& word, const std::vector<std::string>& candidates) {
  std::string best;
  int best_distance = std::numeric_limits<int>::max();
  for (const auto& c : candidates) {
    int d = edit_distance(word, c);
    if (d < best_distance) best_distance = d, best = c;
  }
  int limit = std::max<int>(2, static_cast<int>(word.size()) / 3);
  return best_distance <= limit ? best : "";
}

std::string child_path(const std::string& prefix, const std::string& key) {
  return prefix.empty() ? key : prefix + "." + key;
}

// "model.topologyy: unknown key (did you mean model.topology?)", also finding keys that
// belong to another section ("data.lr" -> "train.lr").
std::string unknown_key_message(const Field& parent, const std::string& prefix,
                                const std::string& key) {
  std::vector<std::string> siblings;
  for (const auto& [k, f] : parent.children) siblings.push_back(k);
  std::string suggestion = closest(key, siblings);
  std::string full;
  if (!suggestion.empty()) {
    full = child_path(prefix, suggestion);
  } else {
    std::vector<std::string> all;
    collect_paths(schema(), "", all);
    for (const auto& p : all) {
      auto dot = p.rfind('.');
      std::string leaf = dot == std::string::npos ? p : p.substr(dot + 1);
      if (leaf == key) {
        full = p;
        break;
      }
    }
  }
  std::string msg = child_path(prefix, key) + ": unknown key";
  if (!full.empty()) msg += " (did you mean " + full + "?)";
  return msg;
}

std::string describe_value(const json& v) {
  if (v.is_string()) return "string " + v.dump();
  if (v.is_boolean()) return std::string("boolean ") + (v.get<bool>() ? "true" : "false");
  if (v.is_number_integer()) return "integer " + v.dump();
  if (v.is_number()) return "number " + v.dump();
  if (v.is_null()) return "null";
  if (v.is_array()) {
    std::string s = v.dump();
    return "array " + (s.size() > 40 ? s.substr(0, 37) + "..." : s);
  }
  return "an object";
}

std::string expected_type(Kind kind) {
  switch (kind) {
    case Kind::Object: return "an object";
    case Kind::String: return "a string";
    case Kind::Int: return "an integer";
    case Kind::Number: return "a number";
    case Kind::Bool: return "a boolean";
    case Kind::StringArray: return "an array of strings";
    case Kind::IntArray: return "an array of integers";
    case Kind::NumberPair: return "an array of 2 numbers";
  }
  return "?";
}

std::string format_number(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

void check_range(const Field& field, double value, const std::string& path, const json& shown) {
  bool low = field.min && (field.min_exclusive ? value <= *field.min : value < *field.min);
  bool high = field.max && (field.max_exclusive ? value >= *field.max : value > *field.max);
  if (!low && !high) return;
  std::string range;
  if (field.min && field.max)
    range = std::string(field.min_exclusive ? "in (" : "in [") + format_number(*field.min) + ", " +
            format_number(*field.max) + (field.max_exclusive ? ")" : "]");
  else if (field.min)
    range = std::string(field.min_exclusive ? "> " : ">= ") + format_number(*field.min);
  else
    range = std::string(field.max_exclusive ? "< " : "<= ") + format_number(*field.max);
  throw std::runtime_error(path + ": must be " + range + ", got " + shown.dump());
}

void check_choice(const Field& field, const std::string& value, const std::string& path,
                  const std::string& what) {
  if (field.choices.empty()) return;
  if (std::find(field.choices.begin(), field.choices.end(), value) != field.choices.end()) return;
  std::string msg = path + ": unknown " + what + " \"" + value + "\" (expected one of " +
                    quoted_list(field.choices) + ")";
  std::string suggestion = closest(value, field.choices);
  if (!suggestion.empty()) msg += "; did you mean \"" + suggestion + "\"?";
  throw std::runtime_error(msg);
}

// Checks the keys present in `value` (a partial config is fine): known keys, types, ranges.
// Throws a message starting with the JSON path; the caller prefixes the source.
void check_value(const Field& field, const json& value, const std::string& path) {
  auto type_error = [&] {
    throw std::runtime_error(path + ": expected " + expected_type(field.kind) + ", got " +
                             describe_value(value));
  };
  switch (field.kind) {
    case Kind::Object:
      if (!value.is_object()) type_error();
      for (const auto& [key, child_value] : value.items()) {
        const Field* child = field.child(key);
        if (!child) throw std::runtime_error(unknown_key_message(field, path, key));
        check_value(*child, child_value, child_path(path, key));
      }
      return;
    case Kind::String:
      if (!value.is_string()) type_error();
      check_choice(field, value.get<std::string>(), path, "value");
      return;
    case Kind::Int:
      if (!value.is_number_integer()) type_error();
      check_range(field, value.get<double>(), path, value);
      if (value.get<double>() > kIntMax || value.get<double>() < -kIntMax)
        throw std::runtime_error(path + ": must be <= 2147483647, got " + value.dump());
      return;
    case Kind::Number:
      if (!value.is_number()) type_error();
      if (!std::isfinite(value.get<double>()))
        throw std::runtime_error(path + ": must be a finite number, got " + value.dump());
      check_range(field, value.get<double>(), path, value);
      return;
    case Kind::Bool:
      if (!value.is_boolean()) type_error();
      return;
    case Kind::StringArray: {
      if (!value.is_array()) type_error();
      std::set<std::string> seen;
      for (std::size_t i = 0; i < value.size(); ++i) {
        std::string item_path = path + "[" + std::to_string(i) + "]";
        if (!value[i].is_string())
          throw std::runtime_error(item_path + ": expected a string, got " +
                                   describe_value(value[i]));
        std::string s = value[i].get<std::string>();
        check_choice(field, s, item_path, field.choice_noun);
        if (!seen.insert(s).second)
          throw std::runtime_error(item_path + ": \"" + s + "\" is listed twice");
      }
      return;
    }
    case Kind::IntArray:
      if (!value.is_array()) type_error();
      for (std::size_t i = 0; i < value.size(); ++i) {
        if (!value[i].is_number_integer())
          throw std::runtime_error(path + "[" + std::to_string(i) + "]: expected an integer, got " +
                                   describe_value(value[i]));
        const double v = value[i].get<double>();
        if (v < -kIntMax || v > kIntMax)
          throw std::runtime_error(path + "[" + std::to_string(i) + "]: out of range, got " +
                                   value[i].dump());
      }
      return;
    case Kind::NumberPair:
      if (!value.is_array() || value.size() != 2) type_error();
      for (std::size_t i = 0; i < 2; ++i) {
        std::string item_path = path + "[" + std::to_string(i) + "]";
        if (!value[i].is_number())
          throw std::runtime_error(item_path + ": expected a number, got " +
                                   describe_value(value[i]));
        check_range(field, value[i].get<double>(), item_path, value[i]);
      }
      return;
  }
}

// Validates the keys of one source (a file without its "base" key, or one override).
void check_source(const json& config, const std::string& source) {
  try {
    check_value(schema(), config, "");
  } catch (const std::runtime_error& e) {
    std::string what = e.what();
    // The root object has an empty path: "": expected an object -> "expected an object".
    if (what.rfind(": ", 0) == 0) what = what.substr(2);
    throw std::runtime_error(source + ": " + what);
  }
}

// Stores every leaf of a resolved config (every key present and checked by the schema) in
// the field it is bound to.
void assign_fields(const Field& field, const json& value, RunConfig& out) {
  if (field.kind != Kind::Object) {
    field.assign(out, value);
    return;
  }
  for (const auto& [key, child] : field.children) assign_fields(child, value.at(key), out);
}

RunConfig to_run_config(const json& c) {
  RunConfig r;
  assign_fields(schema(), c, r);
  // The model is built from two keys of other sections.
  r.model.inputs = r.data.inputs;
  r.model.seed = r.train.seed;
  r.model.precision = nn::precision_from_name(r.train.precision);
  r.model.conv_algorithm = nn::conv_algorithm_from_name(r.train.conv_algorithm);
  r.json = c;
  // Keys newer than the runs they would change, at their defaults, stay out of the recorded
  // config, so a run that does not use them records (and fingerprints) the same JSON as before
  // the keys existed: data.view and data.bev (perspective), train.conv_algorithm (direct).
  json& data = r.json["data"];
  if (r.data.view == defaults().data.view && r.data.bev_cell_m == defaults().data.bev_cell_m) {
    data.erase("view");
    data.erase("bev");
  }
  if (r.train.conv_algorithm == defaults().train.conv_algorithm) r.json["train"].erase("conv_algorithm");
  return r;
}

// Defaults filled in, typed, and the rules that span keys checked (by the layers that own them).
RunConfig finish(const json& merged, const std::string& source) {
  json out = default_config();
  deep_merge(out, merged);
  out.erase("base");
  RunConfig config = to_run_config(out);
  try {
    data::check_data_options(config.data);
    fusion::check_model_options(config.model);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(source + ": " + e.what());
  }
  return config;
}

json parse_file(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec))
    throw std::runtime_error(path + ": no such config file");
  std::string text = nn::read_file(path);
  // JSON allows a key twice in one object and the parser keeps the last: in a config that
  // silently drops the first value, so the callback refuses it, naming the key's path.
  struct Level {
    bool object = false;
    std::set<std::string> keys;
    std::string key;  // the object's current key
  };
  std::vector<Level> levels;
  std::string duplicate;
  const json::parser_callback_t refuse_duplicates = [&](int, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start: levels.push_back({true, {}, {}}); break;
      case json::parse_event_t::array_start: levels.push_back({false, {}, {}}); break;
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end:
        if (!levels.empty()) levels.pop_back();
        break;
      case json::parse_event_t::key: {
        if (levels.empty() || !duplicate.empty()) break;
        Level& level = levels.back();
        level.key = parsed.get<std::string>();
        if (!level.keys.insert(level.key).second)
          for (const Level& l : levels)
            if (l.object) duplicate += (duplicate.empty() ? "" : ".") + l.key;
        break;
      }
      case json::parse_event_t::value: break;
    }
    return true;
  };
  json doc;
  try {
    doc = json::parse(text, refuse_duplicates, false, /*ignore_comments=*/true);
  } catch (const json::exception& e) {
    throw std::runtime_error(path + ": invalid JSON: " + e.what());
  }
  if (doc.is_discarded()) {
    // Parse again with exceptions for the position of the error.
    try {
      json again = json::parse(text, nullptr, true, true);
      (void)again;
    } catch (const json::exception& e) {  // parse_error, and out_of_range for a number like 1e400
      throw std::runtime_error(path + ": invalid JSON: " + e.what());
    }
    throw std::runtime_error(path + ": invalid JSON");
  }
  if (!duplicate.empty())
    throw std::runtime_error(path + ": key '" + duplicate + "' appears twice in one object (JSON "
                             "parsers keep only the last value): keep one");
  if (!doc.is_object())
    throw std::runtime_error(path + ": expected a JSON object, got " + describe_value(doc));
  return doc;
}

std::string resolve_relative(const std::string& from_file, const std::string& relative) {
  fs::path p(relative);
  if (p.is_absolute()) return p.lexically_normal().string();
  fs::path dir = fs::path(from_file).parent_path();
  return (dir / p).lexically_normal().string();
}

// Reads `path` and its chain of bases, validating each file, and returns the deep merge
// (bases first). `chain` holds the canonical paths being loaded, for cycle detection.
json load_chain(const std::string& path, std::vector<std::string>& chain,
                std::vector<std::string>& shown_chain) {
  std::error_code ec;
  std::string key = fs::weakly_canonical(fs::absolute(path), ec).string();
  if (ec) key = fs::absolute(path).lexically_normal().string();
  if (std::find(chain.begin(), chain.end(), key) != chain.end()) {
    throw std::runtime_error(shown_chain.back() + ": base: inheritance cycle " +
                             join(shown_chain, " -> ") + " -> " + path);
  }
  json doc = parse_file(path);
  chain.push_back(key);
  shown_chain.push_back(path);
  json merged = json::object();
  if (doc.contains("base")) {
    if (!doc["base"].is_string())
      throw std::runtime_error(path + ": base: expected a string (a path relative to this file), got " +
                               describe_value(doc["base"]));
    std::string base_rel = doc["base"];
    std::string base_path = resolve_relative(path, base_rel);
    if (!fs::is_regular_file(base_path, ec))
      throw std::runtime_error(path + ": base: cannot find \"" + base_rel + "\" (looked for " +
                               base_path + ")");
    merged = load_chain(base_path, chain, shown_chain);
    doc.erase("base");
  }
  check_source(doc, path);
  deep_merge(merged, doc);
  chain.pop_back();
  shown_chain.pop_back();
  return merged;
}

json load_merged(const std::string& path) {
  std::vector<std::string> chain, shown;
  return load_chain(path, chain, shown);
}

}  // namespace

int edit_distance(const std::string& a, const std::string& b) {
  // Optimal string alignment: insertions, deletions, substitutions and adjacent
  // transpositions ("aid" -> "adi") each cost 1.
  const std::size_t n = a.size(), m = b.size();
  std::vector<std::vector<int>> d(n + 1, std::vector<int>(m + 1));
  for (std::size_t i = 0; i <= n; ++i) d[i][0] = static_cast<int>(i);
  for (std::size_t j = 0; j <= m; ++j) d[0][j] = static_cast<int>(j);
  for (std::size_t i = 1; i <= n; ++i) {
    for (std::size_t j = 1; j <= m; ++j) {
      int cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  }
  return d[n][m];
}

void deep_merge(json& target, const json& patch) {
  if (!target.is_object() || !patch.is_object()) {
    target = patch;
    return;
  }
  for (const auto& [key, value] : patch.items()) {
    if (value.is_object() && target.contains(key) && target[key].is_object())
      deep_merge(target[key], value);
    else
      target[key] = value;
  }
}

json default_config() { return defaults_of(schema()); }

void apply_override(json& config, const std::string& assignment) {
  const std::string source = "--set " + assignment;
  auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw std::runtime_error(source + ": expected KEY=VALUE, e.g. --set model.base=32");
  std::string path = assignment.substr(0, eq);
  std::string text = assignment.substr(eq + 1);

  std::vector<std::string> parts;
  std::stringstream ss(path);
  for (std::string part; std::getline(ss, part, '.');) parts.push_back(part);
  const Field* field = &schema();
  std::string prefix;
  for (const auto& part : parts) {
    const Field* child = field->kind == Kind::Object ? field->child(part) : nullptr;
    if (!child) {
      if (field->kind != Kind::Object)
        throw std::runtime_error(source + ": " + prefix + " is a value, not a section");
      throw std::runtime_error(source + ": " + unknown_key_message(*field, prefix, part));
    }
    prefix = child_path(prefix, part);
    field = child;
  }
  json value = json::parse(text, nullptr, false);
  if (value.is_discarded()) value = text;

  json patch = value;
  for (auto it = parts.rbegin(); it != parts.rend(); ++it) patch = json{{*it, patch}};
  check_source(patch, source);
  // Replace the leaf (arrays and scalars) or merge (a section given as an object).
  json* node = &config;
  for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
    if (!node->contains(parts[i]) || !(*node)[parts[i]].is_object())
      (*node)[parts[i]] = json::object();
    node = &(*node)[parts[i]];
  }
  if (value.is_object() && node->contains(parts.back()))
    deep_merge((*node)[parts.back()], value);
  else
    (*node)[parts.back()] = value;
}

RunConfig load_run_config(const std::string& path, const std::vector<std::string>& overrides) {
  json merged = load_merged(path);
  for (const auto& o : overrides) apply_override(merged, o);
  RunConfig config = finish(merged, path);
  // A config to run here: bf16 on a CPU without it is refused now, before a cache or a run
  // folder is written (a checkpoint's config, read by run_config, is checked when its model is
  // built, so it can still be read, or run with --set train.precision=fp32).
  try {
    fusion::check_precision_supported(config.model);
  } catch (const std::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
  return config;
}

RunConfig run_config(const json& config, const std::string& source_name) {
  json copy = config;
  if (copy.is_object()) copy.erase("base");
  check_source(copy, source_name);
  return finish(copy, source_name);
}

json load_config(const std::string& path, const std::vector<std::string>& overrides) {
  return load_run_config(path, overrides).json;
}

json validate_config(const json& config, const std::string& source_name) {
  return run_config(config, source_name).json;
}

void write_resolved_config(const std::string& path, const json& config) {
  nn::write_file_atomic(path, config.dump(2) + "\n");
}

std::string run_name(const RunConfig& c) {
  std::string name = c.model.topology;
  for (const auto& input : c.data.inputs) name += "_" + input;
  return name;
}

bool is_grid(const json& document) {
  return document.is_object() &&
         (document.contains("topologies") || document.contains("inputs") ||
          document.contains("runs"));
}

std::vector<GridRun> load_grid(const std::string& path, const std::vector<std::string>& overrides) {
  json grid = parse_file(path);
  if (!is_grid(grid))
    throw std::runtime_error(path + ": not a grid file (expected \"topologies\" and \"inputs\", or \"runs\")");
  const std::vector<std::string> grid_keys = {"base", "set", "topologies", "inputs", "runs"};
  for (const auto& [key, v] : grid.items()) {
    if (std::find(grid_keys.begin(), grid_keys.end(), key) == grid_keys.end()) {
      std::string s = closest(key, grid_keys);
      throw std::runtime_error(path + ": " + key + ": unknown grid key" +
                               (s.empty() ? "" : " (did you mean " + s + "?)"));
    }
  }
  auto require = [&](bool ok, const std::string& msg) {
    if (!ok) throw std::runtime_error(path + ": " + msg);
  };
  json set = grid.value("set", json::object());
  require(set.is_object(), "set: expected an object, got " + describe_value(set));
  check_source(set, path + ": set");

  std::optional<json> base;
  auto base_config = [&]() -> const json& {
    if (!base) {
      require(grid.contains("base") && grid["base"].is_string(),
              "base: expected a string (the config every run inherits)");
      std::string base_path = resolve_relative(path, grid["base"].get<std::string>());
      std::error_code ec;
      require(fs::is_regular_file(base_path, ec),
              "base: cannot find \"" + grid["base"].get<std::string>() + "\" (looked for " +
                  base_path + ")");
      base = load_merged(base_path);
    }
    return *base;
  };

  // Each candidate: a merged (unresolved) config plus an optional explicit name.
  std::vector<std::pair<std::string, json>> candidates;
  bool product = grid.contains("topologies") || grid.contains("inputs");
  if (product) {
    require(grid.contains("topologies") && grid.contains("inputs"),
            "a grid product needs both \"topologies\" and \"inputs\"");
    const json& topologies = grid["topologies"];
    const json& inputs = grid["inputs"];
    require(topologies.is_array(), "topologies: expected an array of strings");
    require(inputs.is_array(), "inputs: expected an array of arrays of strings");
    for (std::size_t t = 0; t < topologies.size(); ++t) {
      json probe = {{"model", {{"topology", topologies[t]}}}};
      check_source(probe, path + ": topologies[" + std::to_string(t) + "]");
    }
    for (std::size_t i = 0; i < inputs.size(); ++i) {
      json probe = {{"data", {{"inputs", inputs[i]}}}};
      check_source(probe, path + ": inputs[" + std::to_string(i) + "]");
    }
    for (const auto& topology : topologies) {
      for (const auto& in : inputs) {
        // Combinations a topology cannot take are skipped: single needs one input, the fusions two+.
        bool one = in.size() == 1;
        if ((topology == "single") != one) continue;
        json c = base_config();
        deep_merge(c, set);
        c["model"]["topology"] = topology;
        c["data"]["inputs"] = in;
        candidates.emplace_back("", c);
      }
    }
  }
  if (grid.contains("runs")) {
    const json& runs = grid["runs"];
    require(runs.is_array(), "runs: expected an array of objects");
    for (std::size_t r = 0; r < runs.size(); ++r) {
      std::string where = "runs[" + std::to_string(r) + "]";
      const json& run = runs[r];
      if (run.is_string()) {  // shorthand: a config file relative to the grid
        json c = load_merged(resolve_relative(path, run.get<std::string>()));
        deep_merge(c, set);
        candidates.emplace_back("", c);
        continue;
      }
      require(run.is_object(), where + ": expected a config path or an object");
      for (const auto& [key, v] : run.items())
        require(key == "name" || key == "config" || key == "set",
                where + "." + key + ": unknown key (expected name, config or set)");
      json c = run.contains("config")
                   ? load_merged(resolve_relative(path, run["config"].get<std::string>()))
                   : base_config();
      deep_merge(c, set);
      if (run.contains("set")) {
        check_source(run["set"], path + ": " + where + ".set");
        deep_merge(c, run["set"]);
      }
      std::string name;
      if (run.contains("name")) {
        require(run["name"].is_string(), where + ".name: expected a string");
        name = run["name"];
      }
      candidates.emplace_back(name, c);
    }
  }
  std::vector<GridRun> out;
  std::set<std::string> names;
  for (auto& [name, merged] : candidates) {
    for (const auto& o : overrides) apply_override(merged, o);
    RunConfig resolved = finish(merged, path);
    GridRun run{name.empty() ? run_name(resolved) : name, std::move(resolved)};
    require(names.insert(run.name).second, "two runs are named \"" + run.name + "\"");
    out.push_back(std::move(run));
  }
  require(!out.empty(), "the grid has no runs");
  return out;
}

}  // namespace roadfuse::train
