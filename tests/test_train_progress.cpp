// The overall ETA of a cv or an ablation (train/core/progress.h): the cells left at the measured speed
// of the finished ones.
#include <catch2/catch.hpp>

#include <cmath>
#include <thread>

#include "train/core/progress.h"

using namespace roadfuse;
using train::EtaCell;

namespace {

EtaCell cell(EtaCell::State state, double cost, double seconds = 0, bool measured = true,
             double fraction_at_start = 0) {
  EtaCell c;
  c.state = state;
  c.cost = cost;
  c.seconds = seconds;
  c.measured = measured;
  c.fraction_at_start = fraction_at_start;
  return c;
}

}  // namespace

TEST_CASE("overall ETA: the cells left at the speed of the finished ones", "[train][progress]") {
  using S = EtaCell::State;
  // Two folds done in 100 s and 140 s (cost 1 each: 1/120 per second); the third a quarter
  // done; two pending. Left: 0.75 + 2 = 2.75 cells x 120 s.
  std::vector<EtaCell> cv = {cell(S::done, 1, 100), cell(S::done, 1, 140), cell(S::running, 1),
                             cell(S::pending, 1), cell(S::pending, 1)};
  CHECK(train::overall_eta_seconds(cv, 0.25, 30) == Approx(2.75 * 120));
  // Costs weigh the cells: an ablation cell of cost 3 takes three times as long.
  std::vector<EtaCell> grid = {cell(S::done, 2, 50), cell(S::running, 1), cell(S::pending, 3)};
  CHECK(train::overall_eta_seconds(grid, 0.5, 10) == Approx((0.5 + 3) * 25));
  // A fold finished by an earlier run (skipped now, not timed) says nothing about the speed; a
  // resumed one counts only the part done here.
  std::vector<EtaCell> resumed = {cell(S::done, 1, 0, false), cell(S::done, 1, 60, true, 0.5),
                                  cell(S::pending, 1)};
  CHECK(train::overall_eta_seconds(resumed, 0, 0) == Approx(120));
  // Dropped cells (their run failed) are not waited for.
  std::vector<EtaCell> dropped = {cell(S::done, 1, 10), cell(S::dropped, 1), cell(S::pending, 1)};
  CHECK(train::overall_eta_seconds(dropped, 0, 0) == Approx(10));
}

TEST_CASE("overall ETA: before any cell is done, the running cell's own speed", "[train][progress]") {
  using S = EtaCell::State;
  // 40 % of the first fold in 20 s (it had 10 % from an earlier run): 0.3 per 20 s. Left: 0.6 +
  // 1 = 1.6 cells at 1/66.7 per second.
  std::vector<EtaCell> cells = {cell(S::running, 1, 0, true, 0.1), cell(S::pending, 1)};
  CHECK(train::overall_eta_seconds(cells, 0.4, 20) == Approx(1.6 * 20 / 0.3));
  // Nothing measured yet: unknown; nothing left: 0.
  CHECK(std::isnan(train::overall_eta_seconds(cells, 0.1, 0)));
  CHECK(std::isnan(train::overall_eta_seconds({cell(S::pending, 1)}, 0, 0)));
  CHECK(train::overall_eta_seconds({cell(S::done, 1, 5)}, 0, 0) == 0.0);
  CHECK(train::format_duration(NAN) == "?");
}

TEST_CASE("overall progress: cells counted as they start, finish and drop", "[train][progress]") {
  CHECK(train::OverallProgress::current() == nullptr);
  {
    train::OverallProgress overall("ablate", {1, 1, 2});
    CHECK(train::OverallProgress::current() == &overall);
    overall.start(0);
    overall.observe(0.0, 0.5);
    CHECK_THAT(overall.status(), Catch::StartsWith("ablate 0/3 cells done, 3 left, ETA "));
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    overall.finish(0, true);
    overall.start(1);
    overall.drop(1);
    overall.drop(0);  // a finished cell stays done
    overall.start(2);
    overall.observe(0.25, 0.25);  // resumed at a quarter
    const std::string status = overall.status();
    CHECK_THAT(status, Catch::StartsWith("ablate 1/2 cells done, 1 left, ETA "));
    CHECK_THAT(status, !Catch::EndsWith("ETA ?"));
  }
  CHECK(train::OverallProgress::current() == nullptr);
}

TEST_CASE("parallel ETA: pending cells go to the first free worker, in hand-out order", "[train][progress]") {
  using S = EtaCell::State;
  // Speed from the done cells: cost 2 in 20 s and cost 1 in 10 s: 0.1 per second per worker.
  // Two workers: one is 5 s into a cost-1 cell (5 s left), the other idle; pending costs 3, 1, 1
  // in that order: the idle worker takes the 30 s cell, the other takes 10 s + 10 s after its
  // 5 s: max(30, 25) = 30 s.
  std::vector<EtaCell> cells = {cell(S::done, 2, 20), cell(S::done, 1, 10), cell(S::running, 1, 5),
                                cell(S::pending, 3), cell(S::pending, 1), cell(S::pending, 1)};
  CHECK(train::parallel_eta_seconds(cells, 2) == Approx(30));
  // One worker does it all in sequence: 5 + 30 + 10 + 10.
  CHECK(train::parallel_eta_seconds(cells, 1) == Approx(55));
  // A running cell past its expected time is taken as about to finish.
  std::vector<EtaCell> late = {cell(S::done, 1, 10), cell(S::running, 1, 50), cell(S::pending, 1)};
  CHECK(train::parallel_eta_seconds(late, 2) == Approx(10));
  // Cells an earlier run finished and dropped ones say nothing and are not waited for.
  std::vector<EtaCell> mixed = {cell(S::done, 1, 0.01, false), cell(S::done, 1, 10), cell(S::dropped, 5),
                                cell(S::pending, 1)};
  CHECK(train::parallel_eta_seconds(mixed, 2) == Approx(10));
  // Nothing measured yet: unknown; nothing left: 0.
  CHECK(std::isnan(train::parallel_eta_seconds({cell(S::running, 1, 5), cell(S::pending, 1)}, 2)));
  CHECK(train::parallel_eta_seconds({cell(S::done, 1, 5), cell(S::dropped, 1)}, 2) == 0.0);
}

TEST_CASE("overall status: Progress lines carry it where no OverallProgress lives", "[train][progress]") {
  CHECK(train::OverallStatus::current() == nullptr);
  {
    train::OverallStatus status([] { return std::string("cv 1/3 cells done, 1 running, 1 left, ETA 10s (2 ranks)"); });
    REQUIRE(train::OverallStatus::current() == &status);
    CHECK(train::OverallStatus::current()->text() == "cv 1/3 cells done, 1 running, 1 left, ETA 10s (2 ranks)");
  }
  CHECK(train::OverallStatus::current() == nullptr);
}
