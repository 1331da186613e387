#include "train/core/trainer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numeric>
#include <optional>
#include <stdexcept>

#include "data/hash.h"
#include "fusion/output_check.h"
#include "nn/atomic_file.h"
#include "nn/autograd.h"
#include "nn/checkpoint.h"
#include "nn/finite.h"
#include "nn/lr_schedule.h"
#include "nn/optim.h"
#include "nn/replica_sum.h"
#include "nn/rng.h"
#include "nn/threads.h"
#include "train/core/checkpoint_io.h"
#include "train/core/conv_algorithms.h"
#include "train/runs/data_parallel.h"
#include "train/core/interrupt.h"
#include "train/core/metrics_log.h"
#include "train/core/progress.h"
#include "train/core/training_events.h"

namespace roadfuse::train {

namespace fs = std::filesystem;

namespace {

struct Batch {
  nn::Tensor input, road, valid;
};

Batch make_batch(const Subset& subset, const std::vector<int64_t>& order, int64_t begin,
                 int64_t end, int epoch = -1) {
  const SampleSet& set = *subset.set;
  const int64_t n = end - begin;
  const int64_t c = set.channels(), h = set.height(), w = set.width();
  Batch b{nn::Tensor::empty({n, c, h, w}), nn::Tensor::empty({n, 1, h, w}),
          nn::Tensor::empty({n, 1, h, w})};
  for (int64_t i = 0; i < n; ++i) {
    const int64_t sample = subset.indices[static_cast<std::size_t>(order[static_cast<std::size_t>(begin + i)])];
    set.copy(sample, epoch, b.input.data() + i * c * h * w, b.road.data() + i * h * w,
             b.valid.data() + i * h * w);
  }
  return b;
}

std::vector<int64_t> identity_order(int64_t n) {
  std::vector<int64_t> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  return order;
}

// Fisher-Yates with our own RNG, seeded by (train.seed, epoch): independent of how the run
// was interrupted and resumed.
std::vector<int64_t> epoch_order(int64_t n, int64_t seed, int epoch) {
  std::vector<int64_t> order = identity_order(n);
  nn::Rng rng(data::seed_from_key("shuffle/" + std::to_string(seed) + "/" + std::to_string(epoch)));
  for (int64_t i = n - 1; i > 0; --i)
    std::swap(order[static_cast<std::size_t>(i)],
              order[rng.below(static_cast<uint32_t>(i + 1))]);
  return order;
}

void check_compatible(const Subset& subset, const fusion::FusionModel& model, const char* what) {
  if (!subset.set) throw std::invalid_argument(std::string(what) + ": no sample set");
  if (subset.set->channels() != model.input_channels())
    throw std::runtime_error(std::string(what) + ": samples have " +
                             std::to_string(subset.set->channels()) +
                             " input channels, the model expects " +
                             std::to_string(model.input_channels()));
}

// The files a run folder holds, whose "<name>.tmp.<pid>" leftovers of a killed write are ours
// to remove (pictures/ holds PNGs and pr_curves.json).
bool run_folder_file(const std::string& name) {
  static const char* const kFiles[] = {"metrics.jsonl", "metrics.csv", "metrics.json",
                                       "config.resolved.json", "per_frame.csv", "per_frame_counts.json",
                                       kConvAlgorithmsFile};
  for (const char* f : kFiles)
    if (name == f) return true;
  const std::string ext = ".safetensors";
  return name.size() > ext.size() && name.compare(name.size() - ext.size(), ext.size(), ext) == 0;
}

bool picture_file(const std::string& name) {
  return name == "pr_curves.json" || (name.size() > 4 && name.compare(name.size() - 4, 4, ".png") == 0);
}

}  // namespace

nn::Tensor training_loss(const nn::Tensor& logits, const nn::Tensor& road, const nn::Tensor& valid,
                         const LossOptions& loss) {
  const std::string& kind = loss.kind;
  const float pos_weight = static_cast<float>(loss.pos_weight);
  if (kind == "bce") return nn::binary_cross_entropy_with_logits(logits, road, valid, pos_weight);
  if (kind == "dice") return nn::soft_dice_loss(logits, road, valid);
  if (kind == "bce_dice")
    return nn::add(nn::binary_cross_entropy_with_logits(logits, road, valid, pos_weight),
                   nn::soft_dice_loss(logits, road, valid));
  throw std::runtime_error("train.loss: unknown loss '" + kind + "' (expected bce, dice or bce_dice)");
}

std::vector<cv::Mat> predict_subset(fusion::FusionModel& model, const Subset& subset,
                                    int64_t begin, int64_t end) {
  check_compatible(subset, model, "predict");
  nn::NoGradGuard no_grad;
  model.eval();
  const std::vector<int64_t> order = identity_order(subset.size());
  Batch b = make_batch(subset, order, begin, end);
  const nn::Tensor logits = model.forward(b.input);
  std::vector<std::string> frames;
  for (int64_t i = begin; i < end; ++i) frames.push_back(subset.set->source_id(subset.indices[static_cast<std::size_t>(i)]));
  fusion::check_frame_logits(model, b.input, logits, frames);
  nn::Tensor prob = nn::sigmoid(logits);
  const int h = subset.set->height(), w = subset.set->width();
  std::vector<cv::Mat> out;
  for (int64_t i = 0; i < end - begin; ++i)
    out.push_back(cv::Mat(h, w, CV_32F, prob.data() + i * h * w).clone());
  return out;
}

std::vector<cv::Mat> spatial_gates(fusion::FusionModel& model, const Subset& subset,
                                   int64_t index) {
  if (!model.attention() || !model.options().attention.spatial) return {};
  check_compatible(subset, model, "spatial gates");
  nn::NoGradGuard no_grad;
  model.eval();
  const std::vector<int64_t> order = identity_order(subset.size());
  Batch b = make_batch(subset, order, index, index + 1);
  const fusion::FusionModel::Trace trace = model.forward_trace(b.input);
  const nn::Tensor& weights = trace.activations.at("attention.enc.0.weights");  // padded size
  const int h = subset.set->height(), w = subset.set->width();
  const int64_t padded_h = weights.size(2), padded_w = weights.size(3);
  std::vector<cv::Mat> out;
  for (int64_t s = 0; s < weights.size(1); ++s) {
    const cv::Mat plane(static_cast<int>(padded_h), static_cast<int>(padded_w), CV_32F,
                        const_cast<float*>(weights.data()) + s * padded_h * padded_w);
    out.push_back(plane(cv::Rect(0, 0, w, h)).clone());
  }
  return out;
}

double evaluate_subset(fusion::FusionModel& model, const Subset& subset, int batch,
                       const LossOptions& loss, eval::RoadEvaluator& evaluator) {
  check_compatible(subset, model, "evaluate");
  nn::NoGradGuard no_grad;
  model.eval();
  const std::vector<int64_t> order = identity_order(subset.size());
  const int h = subset.set->height(), w = subset.set->width();
  double loss_sum = 0.0, weight_sum = 0.0;
  for (int64_t begin = 0; begin < subset.size(); begin += batch) {
    const int64_t end = std::min<int64_t>(begin + batch, subset.size());
    Batch b = make_batch(subset, order, begin, end);
    nn::Tensor logits = model.forward(b.input);
    const double valid_pixels = b.valid.vec().sum();
    loss_sum += training_loss(logits, b.road, b.valid, loss).item() * valid_pixels;
    weight_sum += valid_pixels;
    nn::Tensor prob = nn::sigmoid(logits);
    for (int64_t i = 0; i < end - begin; ++i) {
      const int64_t sample = subset.indices[static_cast<std::size_t>(begin + i)];
      cv::Mat p(h, w, CV_32F, prob.data() + i * h * w);
      cv::Mat road, valid;
      cv::Mat(h, w, CV_32F, b.road.data() + i * h * w).convertTo(road, CV_8U);
      cv::Mat(h, w, CV_32F, b.valid.data() + i * h * w).convertTo(valid, CV_8U);
      evaluator.add(p, road, valid, subset.set->category(sample), subset.set->source_id(sample));
    }
  }
  return weight_sum > 0 ? loss_sum / weight_sum : 0.0;
}

namespace {

// The loss a rank differentiates in data-parallel training: its share of the global batch's
// loss, so that the gradients summed over the ranks are those of one process on the whole batch.
// BCE is a mean over valid pixels: weighted by the rank's share of the batch's valid pixels.
// Dice is not a sum over pixels: each rank's dice on its shard, averaged over the ranks (as
// PyTorch DDP averages), which equals one process's dice only in expectation.
nn::Tensor replica_loss(const nn::Tensor& logits, const nn::Tensor& road, const nn::Tensor& valid,
                        const LossOptions& loss, double valid_share, int ranks) {
  const float pos_weight = static_cast<float>(loss.pos_weight);
  const float bce_weight = static_cast<float>(valid_share);
  const float dice_weight = 1.0f / static_cast<float>(ranks);
  if (loss.kind == "bce")
    return nn::scale(nn::binary_cross_entropy_with_logits(logits, road, valid, pos_weight), bce_weight);
  if (loss.kind == "dice") return nn::scale(nn::soft_dice_loss(logits, road, valid), dice_weight);
  if (loss.kind == "bce_dice")
    return nn::add(
        nn::scale(nn::binary_cross_entropy_with_logits(logits, road, valid, pos_weight), bce_weight),
        nn::scale(nn::soft_dice_loss(logits, road, valid), dice_weight));
  throw std::runtime_error("train.loss: unknown loss '" + loss.kind + "' (expected bce, dice or bce_dice)");
}

double valid_pixels(const nn::Tensor& valid) {
  const float* v = valid.data();
  int64_t n = 0;
  for (int64_t i = 0; i < valid.numel(); ++i) n += v[i] != 0.0f;
  return static_cast<double>(n);
}

}  // namespace

double road_share(const Subset& subset) {
  if (!subset.set) throw std::logic_error("road_share: a subset without samples");
  const SampleSet& set = *subset.set;
  const std::size_t plane = static_cast<std::size_t>(set.height()) * static_cast<std::size_t>(set.width());
  std::vector<float> input(plane * static_cast<std::size_t>(set.channels())), road(plane), valid(plane);
  double on_road = 0.0, counted = 0.0;
  for (int64_t i : subset.indices) {
    set.copy(i, -1, input.data(), road.data(), valid.data());
    for (std::size_t p = 0; p < plane; ++p) {
      on_road += double{road[p]} * valid[p];
      counted += valid[p];
    }
  }
  if (!(counted > 0.0)) throw std::runtime_error("train: the training split has no valid pixel to learn from");
  return on_road / counted;
}

float set_head_bias_prior(fusion::FusionModel& model, const Subset& train, double pos_weight) {
  const double share = std::clamp(road_share(train), 1e-4, 1.0 - 1e-4);
  const float bias = static_cast<float>(std::log(pos_weight * share / (1.0 - share)));
  nn::Conv2d& head = model.head();
  for (int64_t o = 0; o < head.bias.numel(); ++o) head.bias.data()[o] = bias;
  return bias;
}

TrainResult train_model(const TrainOptions& options, const Subset& train, const Subset& val) {
  const RunConfig& config = options.config;
  const TrainSettings& tc = config.train;
  const int epochs = tc.epochs;
  const int batch = tc.batch;
  const int64_t seed = static_cast<int64_t>(tc.seed);
  const int log_every = std::max(1, tc.log_every);
  const int patience = tc.early_stopping;
  if (train.size() == 0) throw std::runtime_error("train: the training split has no samples");
  fusion::check_precision_supported(config.model);  // before anything is written
  // Data parallelism: every rank runs this function; rank 0 alone validates and writes.
  const Communicator& group = options.group ? *options.group : self();
  const bool parallel = group.size() > 1;
  const bool writer = group.is_root();
  const bool sync_bn = parallel && config.model.sync_bn && config.model.batch_norm;
  const int64_t steps_per_epoch = (train.size() + batch - 1) / batch;
  check_batch_covers_ranks(batch, group.size());
  if (sync_bn) {
    const int64_t last_batch = train.size() - (steps_per_epoch - 1) * batch;
    if (std::min<int64_t>(batch, last_batch) < group.size())
      throw std::runtime_error(
          "model.sync_bn: every rank needs samples of every batch, but with train.batch " +
          std::to_string(batch) + " and " + std::to_string(train.size()) +
          " training samples a batch has " + std::to_string(std::min<int64_t>(batch, last_batch)) +
          " samples for " + std::to_string(group.size()) +
          " ranks; use fewer ranks or a train.batch such that every batch has at least one per rank");
  }

  std::error_code ec;
  fs::create_directories(options.out_dir, ec);
  if (ec || !fs::is_directory(options.out_dir))
    throw std::runtime_error(options.out_dir + ": cannot create the run folder: " + ec.message());
  if (writer) {
    nn::remove_stale_temp_files(options.out_dir, run_folder_file);
    nn::remove_stale_temp_files(options.out_dir + "/pictures", picture_file);
  }

  fusion::FusionModel model(config.model);
  check_compatible(train, model, "train");
  // A resumed run loads its head below; a fresh one starts it at the road prior.
  if (tc.head_bias == "prior" && !options.resume) {
    const float bias = set_head_bias_prior(model, train, tc.loss.pos_weight);
    if (writer)
      std::fprintf(stderr, "%s: head bias %.4f, the logit of the training split's road share (train.head_bias)\n",
                   options.label.c_str(), bias);
  }
  auto optimizer = nn::make_optimizer(tc.optimizer, model.named_parameters());
  const nn::LrSchedule schedule = nn::LrSchedule::from_options(tc.schedule, tc.optimizer.lr, epochs);
  std::optional<MetricsLog> log;
  if (writer) log.emplace(options.out_dir);

  TrainResult result;
  result.last_checkpoint = options.out_dir + "/last.safetensors";
  result.best_checkpoint = options.out_dir + "/best.safetensors";
  RunState state;
  state.fold = options.fold;
  if (options.resume) {
    if (!fs::exists(result.last_checkpoint))
      throw std::runtime_error(result.last_checkpoint +
                               ": no checkpoint to resume from (run without --resume to start)");
    state = load_run_checkpoint(result.last_checkpoint, model, optimizer.get(), config.json);
    // Every rank has read the checkpoint before rank 0 tidies the folder.
    group.barrier();
    if (writer) {
      // A kill after the last save's commit may have left the previous optimizer file.
      nn::remove_uncommitted_optimizer_files(nn::committed_checkpoint_paths(result.last_checkpoint));
      log->truncate_after(state.step);
    }
  } else if (writer) {
    log->truncate_after(-1);  // a fresh run starts a fresh log
  }
  // Written only now: a refused resume (another architecture) must not overwrite the run's config.
  if (writer) write_resolved_config(options.out_dir + "/config.resolved.json", config.json);
  // train.conv_algorithm auto: the per-layer choices, measured once per run folder and recorded.
  if (const int measured = prepare_conv_algorithms(
          model, static_cast<int>((batch + group.size() - 1) / group.size()), config.data.height,
          config.data.width, options.out_dir, group);
      measured > 0 && writer)
    std::fprintf(stderr, "%s: train.conv_algorithm auto: measured %d layer shapes, recorded in %s/%s\n",
                 options.label.c_str(), measured, options.out_dir.c_str(), kConvAlgorithmsFile);
  result.best_epoch = state.best_epoch;
  result.best_val_maxf = state.best_val_maxf;
  result.steps = state.step;
  if (state.finished) {
    result.finished = true;
    result.epochs_done = state.epoch;
    return result;
  }

  install_interrupt_handlers();
  std::optional<Progress> progress;
  if (writer) progress.emplace(options.label);
  std::optional<TrainingEvents> events;  // rank 0's TensorBoard files (train.tensorboard)
  if (writer && tc.tensorboard)
    events.emplace(options.out_dir + "/tb", options.dataset_root,
                   [&progress](const std::string& line) { progress->message(line); });
  const auto provenance = [&options] {
    return options.provenance ? options.provenance() : nlohmann::json();
  };
  // The same tensors throughout (loading a checkpoint copies values into them).
  const nn::NamedTensors parameters = model.named_parameters();
  const nn::NamedTensors buffers = model.named_buffers();
  check_ranks_agree(group, parameters, "at the start (step " + std::to_string(state.step) + ")");
  std::optional<nn::ReplicaSumScope> replica_statistics;
  if (sync_bn)
    replica_statistics.emplace([&group](double* values, int64_t n) { group.allreduce_sum(values, n); });
  // `global_step` as in metrics.jsonl: the optimizer step that produced the value.
  const auto non_finite = [&](const std::string& what, const std::string& bad, int epoch,
                              int64_t s, int64_t global_step) {
    return std::runtime_error(
        "train: " + what + " became non-finite at epoch " + std::to_string(epoch + 1) +
        ", step " + std::to_string(s + 1) + " (global step " + std::to_string(global_step) +
        "): " + bad + " (try a lower train.lr); the last good checkpoint is kept at " +
        (fs::exists(result.last_checkpoint) ? result.last_checkpoint : std::string("(none yet)")));
  };

  for (int epoch = state.epoch; epoch < epochs; ++epoch) {
    optimizer->set_lr(schedule.lr_at(epoch));
    const std::vector<int64_t> order = epoch_order(train.size(), seed, epoch);
    model.train();
    double loss_window = 0.0;
    int window = 0;
    for (int64_t s = state.step_in_epoch; s < steps_per_epoch; ++s) {
      // Data parallel: the ranks stop together, at the first step any of them saw the signal.
      if (group.allreduce_max(interrupt_requested() ? 1 : 0) != 0) {
        state.epoch = epoch;
        state.step_in_epoch = s;
        // What is saved holds every rank's statistics so far, as at an epoch's end.
        if (parallel && !sync_bn) average_batch_norm_statistics(group, buffers);
        if (writer) {
          save_run_checkpoint(result.last_checkpoint, model, optimizer.get(), config.json, state, provenance());
          progress->message("interrupted by signal " + std::to_string(interrupt_signal()) +
                            ": checkpoint written to " + result.last_checkpoint +
                            " (" + options.continue_hint + ")");
        }
        group.barrier();  // the checkpoint is whole before any rank exits
        result.interrupted = true;
        result.epochs_done = epoch;
        return result;
      }
      const int64_t begin = s * batch, end = std::min<int64_t>(begin + batch, train.size());
      float value = 0.0f;
      if (!parallel) {
        Batch b = make_batch(train, order, begin, end, epoch);
        nn::Tensor logits = model.forward(b.input);
        nn::Tensor loss = training_loss(logits, b.road, b.valid, tc.loss);
        value = loss.item();
        if (!std::isfinite(value)) nn::autograd::clear_tape();
        else loss.backward();
      } else {
        const auto [shard_begin, shard_end] = batch_shard(begin, end, group.rank(), group.size());
        // Dropout masks from a stream per (seed, step, rank): another rank's shard must not
        // reuse this one's masks, and a resumed run draws the same ones without saved state.
        if (config.model.dropout > 0)
          model.dropout_rng().seed_with(data::seed_from_key(
              "dropout/" + std::to_string(seed) + "/" + std::to_string(state.step) + "/" +
              std::to_string(group.rank())));
        if (shard_end > shard_begin) {
          Batch b = make_batch(train, order, shard_begin, shard_end, epoch);
          double counts[1] = {valid_pixels(b.valid)};
          const double local_valid = counts[0];
          group.allreduce_sum(counts, 1);
          const double share = counts[0] > 0 ? local_valid / counts[0] : 0.0;
          nn::Tensor logits = model.forward(b.input);
          nn::Tensor loss = replica_loss(logits, b.road, b.valid, tc.loss, share, group.size());
          double total[1] = {loss.item()};
          group.allreduce_sum(total, 1);  // NaN anywhere is NaN everywhere: all ranks stop
          value = static_cast<float>(total[0]);
          if (!std::isfinite(value)) nn::autograd::clear_tape();
          else loss.backward();
        } else {
          // No sample for this rank in a short last batch: no gradient, zeros in the sums.
          double counts[1] = {0.0};
          group.allreduce_sum(counts, 1);
          double total[1] = {0.0};
          group.allreduce_sum(total, 1);
          value = static_cast<float>(total[0]);
        }
        if (std::isfinite(value)) sum_gradients(group, parameters);
      }
      if (!std::isfinite(value)) {
        throw std::runtime_error(
            "train: the loss became " + std::string(std::isnan(value) ? "NaN" : "infinite") +
            " at epoch " + std::to_string(epoch + 1) + ", step " + std::to_string(s + 1) +
            " (try a lower train.lr); the last good checkpoint is kept at " +
            (fs::exists(result.last_checkpoint) ? result.last_checkpoint : std::string("(none yet)")));
      }
      // Checked before the step, so that a bad gradient never reaches the weights.
      if (const std::string bad = nn::first_non_finite_gradient(parameters); !bad.empty())
        throw non_finite("a gradient", bad, epoch, s, state.step + 1);
      optimizer->step();
      optimizer->zero_grad();
      ++state.step;
      loss_window += value;
      ++window;
      if (state.step % log_every == 0) {
        if (writer)
          log->append({{"kind", "step"}, {"epoch", epoch + 1}, {"step", state.step},
                       {"loss", loss_window / window}, {"lr", optimizer->lr()}});
        if (events) events->step(state.step, loss_window / window, optimizer->lr());
        loss_window = 0.0;
        window = 0;
      }
      if (writer) progress->update(epoch, epochs, s + 1, steps_per_epoch, value, end);
      if (options.after_step) options.after_step(state.step, model);
      // The weights after the step and the BatchNorm statistics of the forward pass (cheap next
      // to the step itself); no checkpoint is written after a failure here.
      if (const std::string bad = nn::first_non_finite(parameters); !bad.empty())
        throw non_finite("a weight", bad, epoch, s, state.step);
      if (const std::string bad = nn::first_non_finite(buffers); !bad.empty())
        throw non_finite("a BatchNorm statistic", bad, epoch, s, state.step);
    }
    state.step_in_epoch = 0;
    check_ranks_agree(group, parameters, "after epoch " + std::to_string(epoch + 1));
    // Each rank's batch-norm statistics followed its own shards (sync_bn keeps them equal): rank 0
    // validates and saves their mean over the ranks.
    if (parallel && !sync_bn) average_batch_norm_statistics(group, buffers);

    nlohmann::json record = {{"kind", "epoch"}, {"epoch", epoch + 1}, {"step", state.step},
                             {"lr", optimizer->lr()}};
    bool improved = false;
    // Rank 0 validates (with the ranks' mean BatchNorm statistics) and tells the others
    // what the epoch decided.
    if (writer) {
      if (val.size() > 0) {
        eval::RoadEvaluator evaluator;
        const double val_loss = evaluate_subset(model, val, batch, tc.loss, evaluator);
        const eval::RoadMetrics m = evaluator.metrics(eval::RoadEvaluator::kAll);
        record["val_loss"] = val_loss;
        record["val_maxf"] = m.maxf;
        record["val_ap"] = m.ap;
        if (events) {
          events->validation(state.step, val_loss, m);
          events->overlay(state.step, model, val, m.threshold_byte);
        }
        improved = m.maxf > state.best_val_maxf;
        if (improved) {
          state.best_val_maxf = m.maxf;
          state.best_epoch = epoch;
          state.stale_epochs = 0;
        } else {
          ++state.stale_epochs;
        }
      } else {
        improved = true;  // without validation, the latest model is the best we know
        state.best_epoch = epoch;
      }
    }
    if (parallel) {
      nlohmann::json decided = {{"record", record},
                                {"improved", improved},
                                {"best_val_maxf", state.best_val_maxf},
                                {"best_epoch", state.best_epoch},
                                {"stale_epochs", state.stale_epochs}};
      group.broadcast(decided);
      record = decided.at("record");
      improved = decided.at("improved").get<bool>();
      state.best_val_maxf = decided.at("best_val_maxf").get<double>();
      state.best_epoch = decided.at("best_epoch").get<int>();
      state.stale_epochs = decided.at("stale_epochs").get<int>();
    }
    state.epoch = epoch + 1;
    const bool stop_early = patience > 0 && state.stale_epochs >= patience;
    state.finished = state.epoch >= epochs || stop_early;
    if (writer) {
      // The epoch's record first: a kill before the last checkpoint's commit resumes from the
      // previous one, which drops the record (truncate_after) and writes it again.
      log->append(record);
      if (improved) save_run_checkpoint(result.best_checkpoint, model, nullptr, config.json, state, provenance());
      save_run_checkpoint(result.last_checkpoint, model, optimizer.get(), config.json, state, provenance());
      char line[160];
      std::snprintf(line, sizeof line, "epoch %d/%d done: val MaxF %.4f (best %.4f at epoch %d)",
                    epoch + 1, epochs, record.value("val_maxf", 0.0), state.best_val_maxf,
                    state.best_epoch + 1);
      progress->message(line);
      if (stop_early)
        progress->message("early stopping: no better validation MaxF for " +
                          std::to_string(patience) + " epochs");
    }
    if (stop_early) break;
  }
  if (writer) progress->finish();
  // The last checkpoint is whole before any rank goes on (to the test scoring, or to exit).
  group.barrier();
  result.finished = true;
  result.epochs_done = state.epoch;
  result.best_epoch = state.best_epoch;
  result.best_val_maxf = state.best_val_maxf;
  result.steps = state.step;
  return result;
}

}  // namespace roadfuse::train
