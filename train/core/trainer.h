#pragma once
// One training run: epochs of Adam (or the configured optimizer) over a training subset,
// validation MaxF every epoch, "best" and "last" checkpoints, logs, resume and clean interrupts.
//
// The run folder holds config.resolved.json, last.safetensors (+ the optimizer file it names,
// last.optim.step<N>.safetensors), best.safetensors, metrics.jsonl / metrics.csv and, once
// evaluated, metrics.json. A kill at any moment leaves a folder that --resume continues (see
// train/core/checkpoint_io.h); the temp files of killed writes are removed when the next run starts.
// A NaN or infinite loss, gradient, weight or BatchNorm statistic stops the run with an error
// naming it; checkpoints never hold one.
// Determinism: the batch order of epoch e is a shuffle seeded by (train.seed, e), so a resumed
// run replays exactly the batches an uninterrupted run would have seen. Data parallel over N
// ranks (TrainOptions::group): the same config, seed, N and threads give the same bits.
#include <functional>
#include <string>

#include "eval/metrics.h"
#include "fusion/model.h"
#include "train/core/config.h"
#include "train/runs/distributed.h"
#include "train/core/samples.h"

namespace roadfuse::train {

struct TrainOptions {
  RunConfig config;          // resolved (train/core/config.h)
  std::string out_dir;       // the run folder; created if missing
  bool resume = false;       // continue from out_dir/last.safetensors
  std::string label = "train";  // prefixes progress lines ("fold 2")
  int fold = -1;                // recorded in checkpoints: the CV fold, -1 for the plain split
  // How the user continues an interrupted run, said when a signal stops it.
  std::string continue_hint = "continue with --resume";
  // The ranks that train this run together (data parallelism): each computes its shard of every
  // batch, the gradients are summed, every rank takes the same step; only rank 0 validates and
  // writes the run folder. self() (the default): this process alone, as without MPI.
  const Communicator* group = &self();
  // Called after every optimizer step with the global step count and the model (tests use it
  // to interrupt, or to corrupt the weights); the non-finite check of the step runs after it.
  std::function<void(int64_t step, fusion::FusionModel& model)> after_step;
  // The provenance record (eval/provenance.h) each checkpoint's metadata carries, made at each
  // save; none when empty.
  std::function<nlohmann::json()> provenance;
  // The KITTI layout root of the samples: the TensorBoard overlay's camera image (train.tensorboard).
  std::string dataset_root;
};

struct TrainResult {
  bool interrupted = false;
  bool finished = false;       // all epochs done, or stopped early by early_stopping
  int epochs_done = 0;
  int best_epoch = -1;         // 0-based; -1 if no validation ran
  double best_val_maxf = -1;
  int64_t steps = 0;
  std::string best_checkpoint, last_checkpoint;
};

TrainResult train_model(const TrainOptions& options, const Subset& train, const Subset& val);

// Forward passes over a subset without recording: fills `evaluator` with the probabilities at
// training resolution and returns the mean loss per valid pixel (as the training loss).
double evaluate_subset(fusion::FusionModel& model, const Subset& subset, int batch,
                       const LossOptions& loss, eval::RoadEvaluator& evaluator);

// The model's road probability (sigmoid of the logits) for samples [begin, end) of a subset,
// one CV_32F height x width map each.
std::vector<cv::Mat> predict_subset(fusion::FusionModel& model, const Subset& subset,
                                    int64_t begin, int64_t end);

// The level-0 spatial gate of an attention-fusion model for sample `index` of a subset: one
// CV_32F height x width map of weights (summing to 1 over the streams) per stream, in the order
// of model.plan().streams. Empty for other topologies and without model.attention.spatial.
std::vector<cv::Mat> spatial_gates(fusion::FusionModel& model, const Subset& subset,
                                   int64_t index);

// The share of road among the valid pixels of a subset's samples, as stored (epoch -1).
// Throws when the subset has no valid pixel.
double road_share(const Subset& subset);

// train.head_bias "prior": sets the head's bias to log(pos_weight * s / (1 - s)), s the road
// share of `train` clamped to [1e-4, 1 - 1e-4], the constant logit that minimises the BCE. At the
// usual initialisation (bias ~ 0, probabilities ~ 0.5) most pixels are not road, so the first
// gradients push every head weight the same way, negative; over ReLU features (all >= 0) such a
// head can mark road only by the absence of features, and some initialisations never recover
// (docs/SYNTH.md). Returns the bias.
float set_head_bias_prior(fusion::FusionModel& model, const Subset& train, double pos_weight);

// The loss named by train.loss ("bce", "dice", "bce_dice") on logits [N,1,H,W].
nn::Tensor training_loss(const nn::Tensor& logits, const nn::Tensor& road, const nn::Tensor& valid,
                         const LossOptions& loss);

}  // namespace roadfuse::train
