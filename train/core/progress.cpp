#include "train/core/progress.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>

namespace roadfuse::train {

std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const long s = std::lround(seconds);
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof buf, "%ldh%02ldm", s / 3600, (s / 60) % 60);
  else if (s >= 60)
    std::snprintf(buf, sizeof buf, "%ldm%02lds", s / 60, s % 60);
  else
    std::snprintf(buf, sizeof buf, "%lds", s);
  return buf;
}

Progress::Progress(std::string label, double interval_s)
    : label_(std::move(label)),
      interval_s_(interval_s),
      tty_(::isatty(STDERR_FILENO) == 1),
      epoch_start_(std::chrono::steady_clock::now()),
      last_print_(epoch_start_),
      run_start_(epoch_start_) {}

void Progress::update(int epoch, int epochs, int64_t step, int64_t steps, double loss,
                      int64_t images) {
  const auto now = std::chrono::steady_clock::now();
  if (epoch != current_epoch_) {
    current_epoch_ = epoch;
    epoch_start_ = now;
  }
  const double elapsed = std::chrono::duration<double>(now - epoch_start_).count();
  const double since_print = std::chrono::duration<double>(now - last_print_).count();
  const bool last = step == steps;
  if (!tty_ && since_print < interval_s_ && !last) return;
  if (tty_ && since_print < 0.1 && !last) return;
  last_print_ = now;
  const double ips = elapsed > 0 ? static_cast<double>(images) / elapsed : 0.0;
  const double frac = steps > 0 ? static_cast<double>(step) / static_cast<double>(steps) : 1.0;
  // ETA for the whole run: the rest of this epoch plus the remaining epochs at this pace.
  const double epoch_eta = frac > 0 ? elapsed / frac * (1.0 - frac) : NAN;
  const double run_eta = frac > 0 ? epoch_eta + elapsed / frac * (epochs - epoch - 1) : NAN;
  char line[256];
  if (tty_) {
    constexpr int kWidth = 24;
    const int filled = static_cast<int>(frac * kWidth);
    std::string bar(static_cast<std::size_t>(filled), '#');
    bar.append(static_cast<std::size_t>(kWidth - filled), '.');
    std::snprintf(line, sizeof line, "\r%s epoch %d/%d [%s] %lld/%lld loss %.4f %.1f img/s ETA %s ",
                  label_.c_str(), epoch + 1, epochs, bar.c_str(), static_cast<long long>(step),
                  static_cast<long long>(steps), loss, ips, format_duration(run_eta).c_str());
    std::fputs(line, stderr);
    drawn_ = true;
  } else {
    std::snprintf(line, sizeof line, "%s epoch %d/%d step %lld/%lld loss %.4f %.1f img/s ETA %s\n",
                  label_.c_str(), epoch + 1, epochs, static_cast<long long>(step),
                  static_cast<long long>(steps), loss, ips, format_duration(run_eta).c_str());
    std::fputs(line, stderr);
  }
  std::fflush(stderr);
}

void Progress::message(const std::string& message) {
  if (drawn_) std::fputc('\n', stderr);
  drawn_ = false;
  std::fprintf(stderr, "%s %s\n", label_.c_str(), message.c_str());
  std::fflush(stderr);
}

void Progress::finish() {
  if (drawn_) std::fputc('\n', stderr);
  drawn_ = false;
  std::fflush(stderr);
}

}  // namespace roadfuse::train
