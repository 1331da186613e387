#pragma once
// Training progress on stderr: a redrawn bar on a terminal, a plain line every few seconds
// otherwise (logs, CI), so neither floods nor goes silent.
#include <chrono>
#include <cstdint>
#include <string>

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

}  // namespace roadfuse::train
