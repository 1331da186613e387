#pragma once
// Training progress on stderr: a redrawn bar on a terminal, a plain line every few seconds
// otherwise (logs, CI), so neither floods nor goes silent.
#include <chrono>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace roadfuse::train {

class Progress {
 public:
  // `label` prefixes every line ("fold 2"); `interval_s` paces the plain-line fallback.
  explicit Progress(std::string label, double interval_s = 5.0);
  // Reports step `step` of `steps` in epoch `epoch` of `epochs` after `images` images this epoch.
  void update(int epoch, int epochs, int64_t step, int64_t steps, double loss, int64_t images);
  // Ends the current bar line (on a terminal) and prints `message` on its own line.
  void message(const std::string& message);
  void finish();

 private:
  std::string label_;
  double interval_s_;
  bool tty_;
  bool drawn_ = false;
  std::chrono::steady_clock::time_point epoch_start_, last_print_, run_start_;
  int current_epoch_ = -1;
};

std::string format_duration(double seconds);  // "1h02m", "3m05s", "12s"

// The cells (folds) of a cv or an ablation, for the overall ETA their progress lines carry.
struct EtaCell {
  enum class State { pending, running, done, dropped };
  State state = State::pending;
  double cost = 1;                // relative work (train/runs/cells.h: MACs x epochs)
  bool measured = false;          // done here, timed (not a fold finished by an earlier run)
  double seconds = 0;             // done and measured: its wall seconds
  double fraction_at_start = 0;   // the part an earlier, interrupted run had done
};

// Seconds left for the pending cells and the rest of the running one (done `running_fraction`
// of its work, `running_seconds` after it started), at the speed (cost per second) of the
// measured done cells: the sum of their cost x (1 - fraction_at_start) over the sum of their
// seconds. Before any, at the running cell's own speed so far. NaN when neither is known.
double overall_eta_seconds(const std::vector<EtaCell>& cells, double running_fraction,
                           double running_seconds);

// Seconds until `workers` training in parallel finish `cells`, which are in the order they are
// handed out (train/runs/cells.h: rank 0 gives each pending cell, in order, to the first rank
// that is free). A running cell has run `seconds` so far and takes cost / speed in all; the
// speed is overall_eta_seconds's, from the measured done cells. NaN before any is measured.
double parallel_eta_seconds(const std::vector<EtaCell>& cells, int workers);

// The cells of the cv or ablation this process is running (one at a time): while one lives,
// every Progress line ends with "<what> k/n cells done, m left, ETA ..." (overall_eta_seconds).
class OverallProgress {
 public:
  OverallProgress(std::string what, const std::vector<double>& costs);
  ~OverallProgress();
  OverallProgress(const OverallProgress&) = delete;
  OverallProgress& operator=(const OverallProgress&) = delete;

  void start(std::size_t cell);  // begins now
  void finish(std::size_t cell, bool measured);  // measured: trained or scored here, timed
  void drop(std::size_t cell);   // will not run (its run failed)
  // The running cell has done `now` of its work (epochs and steps, 0..1), `before` just before
  // this step: the first call of a cell takes `before` as what an earlier, interrupted run of it
  // had done, which is not timed here.
  void observe(double before, double now);
  // "<what> k/n cells done, m left, ETA 1h02m"
  std::string status() const;
  static OverallProgress* current();

 private:
  std::string what_;
  std::vector<EtaCell> cells_;
  std::size_t running_ = 0;
  bool fraction_known_ = false;
  double fraction_ = 0;  // of the running cell
  std::chrono::steady_clock::time_point started_;
  OverallProgress* previous_;
};

// A status line for the Progress lines of this process from elsewhere: rank 0 of an MPI cv or
// ablation, whose cells run on every rank (train/runs/cells.h). While one lives and no
// OverallProgress does, every Progress line ends with its text.
class OverallStatus {
 public:
  explicit OverallStatus(std::function<std::string()> text);
  ~OverallStatus();
  OverallStatus(const OverallStatus&) = delete;
  OverallStatus& operator=(const OverallStatus&) = delete;
  std::string text() const { return text_(); }
  static const OverallStatus* current();

 private:
  std::function<std::string()> text_;
  const OverallStatus* previous_;
};

}  // namespace roadfuse::train
