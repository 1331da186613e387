#include "train/core/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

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

double overall_eta_seconds(const std::vector<EtaCell>& cells, double running_fraction,
                           double running_seconds) {
  double cost_done = 0, seconds_done = 0, cost_left = 0;
  const EtaCell* running = nullptr;
  for (const EtaCell& c : cells) {
    if (c.state == EtaCell::State::done && c.measured && c.seconds > 0) {
      cost_done += c.cost * (1.0 - c.fraction_at_start);
      seconds_done += c.seconds;
    } else if (c.state == EtaCell::State::pending) {
      cost_left += c.cost;
    } else if (c.state == EtaCell::State::running) {
      running = &c;
    }
  }
  double speed = NAN;  // cost per second
  if (seconds_done > 0 && cost_done > 0) {
    speed = cost_done / seconds_done;
  } else if (running && running_seconds > 0 && running_fraction > running->fraction_at_start) {
    speed = running->cost * (running_fraction - running->fraction_at_start) / running_seconds;
  }
  if (running) cost_left += running->cost * std::max(0.0, 1.0 - running_fraction);
  if (cost_left == 0) return 0.0;
  return std::isfinite(speed) && speed > 0 ? cost_left / speed : NAN;
}

double parallel_eta_seconds(const std::vector<EtaCell>& cells, int workers) {
  double cost_done = 0, seconds_done = 0;
  for (const EtaCell& c : cells)
    if (c.state == EtaCell::State::done && c.measured && c.seconds > 0) {
      cost_done += c.cost * (1.0 - c.fraction_at_start);
      seconds_done += c.seconds;
    }
  std::vector<double> free_at;  // when each worker is free, in seconds from now
  bool any_left = false;
  for (const EtaCell& c : cells) any_left |= c.state == EtaCell::State::pending || c.state == EtaCell::State::running;
  if (!any_left) return 0.0;
  if (!(seconds_done > 0 && cost_done > 0)) return NAN;
  const double speed = cost_done / seconds_done;
  for (const EtaCell& c : cells)
    if (c.state == EtaCell::State::running) free_at.push_back(std::max(0.0, c.cost / speed - c.seconds));
  while (static_cast<int>(free_at.size()) < std::max(1, workers)) free_at.push_back(0.0);
  for (const EtaCell& c : cells) {
    if (c.state != EtaCell::State::pending) continue;
    auto first = std::min_element(free_at.begin(), free_at.end());
    *first += c.cost / speed;
  }
  return *std::max_element(free_at.begin(), free_at.end());
}

namespace {
OverallProgress* g_overall = nullptr;
const OverallStatus* g_status = nullptr;
}  // namespace

OverallStatus::OverallStatus(std::function<std::string()> text) : text_(std::move(text)), previous_(g_status) {
  g_status = this;
}

OverallStatus::~OverallStatus() { g_status = previous_; }

const OverallStatus* OverallStatus::current() { return g_status; }

OverallProgress::OverallProgress(std::string what, const std::vector<double>& costs)
    : what_(std::move(what)), previous_(g_overall) {
  for (double cost : costs) {
    EtaCell c;
    c.cost = cost;
    cells_.push_back(c);
  }
  g_overall = this;
}

OverallProgress::~OverallProgress() { g_overall = previous_; }

OverallProgress* OverallProgress::current() { return g_overall; }

void OverallProgress::start(std::size_t cell) {
  cells_.at(cell).state = EtaCell::State::running;
  running_ = cell;
  fraction_known_ = false;
  fraction_ = 0;
  started_ = std::chrono::steady_clock::now();
}

void OverallProgress::finish(std::size_t cell, bool measured) {
  EtaCell& c = cells_.at(cell);
  c.state = EtaCell::State::done;
  c.measured = measured;
  c.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
}

void OverallProgress::drop(std::size_t cell) {
  if (cells_.at(cell).state != EtaCell::State::done) cells_[cell].state = EtaCell::State::dropped;
}

void OverallProgress::observe(double before, double now) {
  EtaCell& c = cells_.at(running_);
  if (c.state != EtaCell::State::running) return;
  if (!fraction_known_) c.fraction_at_start = before;
  fraction_known_ = true;
  fraction_ = now;
}

std::string OverallProgress::status() const {
  std::size_t done = 0, left = 0;
  for (const EtaCell& e : cells_) {
    if (e.state == EtaCell::State::done) ++done;
    else if (e.state != EtaCell::State::dropped) ++left;
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
  return what_ + " " + std::to_string(done) + "/" + std::to_string(done + left) + " cells done, " +
         std::to_string(left) + " left, ETA " +
         format_duration(overall_eta_seconds(cells_, fraction_, seconds));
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
  OverallProgress* overall_progress = OverallProgress::current();
  if (overall_progress && steps > 0) {
    const double per_step = 1.0 / static_cast<double>(steps), per_epoch = 1.0 / std::max(1, epochs);
    overall_progress->observe((epoch + static_cast<double>(step - 1) * per_step) * per_epoch,
                              (epoch + static_cast<double>(step) * per_step) * per_epoch);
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
  // A cell of a cv or an ablation: the whole job's ETA too.
  std::string overall;
  if (overall_progress) overall = " | " + overall_progress->status();
  else if (const OverallStatus* status = OverallStatus::current()) overall = " | " + status->text();
  char line[512];
  if (tty_) {
    constexpr int kWidth = 24;
    const int filled = static_cast<int>(frac * kWidth);
    std::string bar(static_cast<std::size_t>(filled), '#');
    bar.append(static_cast<std::size_t>(kWidth - filled), '.');
    std::snprintf(line, sizeof line, "\r%s epoch %d/%d [%s] %lld/%lld loss %.4f %.1f img/s ETA %s%s ",
                  label_.c_str(), epoch + 1, epochs, bar.c_str(), static_cast<long long>(step),
                  static_cast<long long>(steps), loss, ips, format_duration(run_eta).c_str(),
                  overall.c_str());
    std::fputs(line, stderr);
    drawn_ = true;
  } else {
    std::snprintf(line, sizeof line, "%s epoch %d/%d step %lld/%lld loss %.4f %.1f img/s ETA %s%s\n",
                  label_.c_str(), epoch + 1, epochs, static_cast<long long>(step),
                  static_cast<long long>(steps), loss, ips, format_duration(run_eta).c_str(),
                  overall.c_str());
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
