#pragma once
// Cross-validation and ablation over the ranks of an MPI job: every (run, fold) is a cell; rank
// 0 hands the cells out one at a time, the most expensive first (model MACs x epochs), so that
// the ranks finish close together; every rank, rank 0 included, trains the cells it gets alone
// with its own threads (a scheduler thread of rank 0 answers the others meanwhile). The cells
// write their fold folders exactly as one process would, and rank 0 writes the reports once
// every cell is done, from the same numbers, so the reports are the same bytes.
#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "train/runs/distributed.h"

namespace roadfuse::train {

struct Cell {
  int run = 0;     // index of its run (the grid's order; 0 for cv)
  int fold = 0;
  double cost = 0; // relative: multiply-accumulates per image x epochs
  bool finished_before = false;  // an earlier run finished it: not timed for the overall ETA
};

struct CellOutcome {
  enum class Status { Done, Failed, Interrupted, Skipped };
  Status status = Status::Skipped;
  std::string error;         // Failed: what the cell threw
  nlohmann::json test;       // Done: scores_to_json of the test frames (metrics.json "test")
};

// Runs `cells` over the ranks of `group`, calling train_cell on the rank that gets one. A cell
// that fails marks its run failed: the run's cells not yet handed out are Skipped (one process
// would not have trained them) and every other run goes on. An Interrupted cell stops the
// handing out. Returns every cell's outcome (in the order of `cells`) on rank 0, nothing on
// the others. `runs_failed_before` marks runs that failed before any cell (rank 0 only).
// With a `what` ("cv", "ablate") and two or more ranks, rank 0 keeps the overall ETA of the job
// (parallel_eta_seconds, train/core/progress.h): its own progress lines end with
// "<what> k/n cells done, r running, m left, ETA 1h02m (2 ranks)", and it prints that line
// whenever a cell ends.
std::vector<CellOutcome> run_cells(const Communicator& group, const std::vector<Cell>& cells,
                                   const std::function<CellOutcome(const Cell&)>& train_cell,
                                   const std::vector<bool>& runs_failed_before = {},
                                   const std::string& what = "");

// The order rank 0 hands cells out in: by cost, highest first; equal costs in their given order.
std::vector<std::size_t> cell_order(const std::vector<Cell>& cells);

nlohmann::json outcome_to_json(const CellOutcome& outcome);
CellOutcome outcome_from_json(const nlohmann::json& j);

}  // namespace roadfuse::train
