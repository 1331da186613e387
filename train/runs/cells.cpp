#include "train/runs/cells.h"

#include <algorithm>
#include <chrono>
#include <exception>
#include <iostream>
#include <mutex>
#include <numeric>
#include <optional>
#include <thread>

#include "train/core/interrupt.h"

namespace roadfuse::train {

namespace {

constexpr int kTagToScheduler = 701;    // a rank's outcome of its last cell, asking for the next
constexpr int kTagFromScheduler = 702;  // the next cell, or stop

const char* status_name(CellOutcome::Status s) {
  switch (s) {
    case CellOutcome::Status::Done: return "done";
    case CellOutcome::Status::Failed: return "failed";
    case CellOutcome::Status::Interrupted: return "interrupted";
    case CellOutcome::Status::Skipped: return "skipped";
  }
  return "?";
}

// Rank 0's queue of cells, shared by its scheduler thread (answering the other ranks) and its
// main thread (training cells itself).
class CellQueue {
 public:
  CellQueue(const std::vector<Cell>& cells, const std::vector<bool>& runs_failed)
      : cells_(cells), order_(cell_order(cells)), outcomes_(cells.size()) {
    int runs = 0;
    for (const Cell& c : cells) runs = std::max(runs, c.run + 1);
    run_failed_.assign(static_cast<std::size_t>(runs), false);
    for (std::size_t r = 0; r < runs_failed.size() && r < run_failed_.size(); ++r)
      run_failed_[r] = runs_failed[r];
  }

  // The next cell to train, or nothing when all are handed out (or an interrupt stopped it).
  std::optional<std::size_t> take() {
    std::lock_guard lock(mutex_);
    while (!stopping_ && next_ < order_.size()) {
      const std::size_t cell = order_[next_++];
      if (run_failed_[static_cast<std::size_t>(cells_[cell].run)]) continue;  // stays Skipped
      return cell;
    }
    return std::nullopt;
  }

  void report(std::size_t cell, CellOutcome outcome) {
    std::lock_guard lock(mutex_);
    if (outcome.status == CellOutcome::Status::Failed)
      run_failed_[static_cast<std::size_t>(cells_[cell].run)] = true;
    if (outcome.status == CellOutcome::Status::Interrupted) stopping_ = true;
    outcomes_[cell] = std::move(outcome);
  }

  std::vector<CellOutcome> outcomes() {
    std::lock_guard lock(mutex_);
    return outcomes_;
  }

 private:
  std::mutex mutex_;
  const std::vector<Cell>& cells_;
  std::vector<std::size_t> order_;
  std::size_t next_ = 0;
  std::vector<bool> run_failed_;
  bool stopping_ = false;
  std::vector<CellOutcome> outcomes_;
};

// Rank 0's scheduler thread: answers every other rank until each has been told to stop. The
// only thread of rank 0 that calls MPI meanwhile (MPI_THREAD_SERIALIZED).
void serve(const Communicator& group, CellQueue& queue) {
  int active = group.size() - 1;
  bool told = false;
  while (active > 0) {
    // Said at once: when mpirun ends the job because a rank died, this may be the last word.
    if (interrupt_requested() && !told) {
      told = true;
      std::cerr << "rank 0: stopping on signal " << interrupt_signal()
                << ": finished cells are kept and running cells save a checkpoint; run the same "
                   "command again to continue\n";
    }
    std::optional<Communicator::Message> message = group.poll_json(kTagToScheduler);
    if (!message) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      continue;
    }
    const nlohmann::json& body = message->body;
    if (body.at("cell").get<int64_t>() >= 0)
      queue.report(body.at("cell").get<std::size_t>(), outcome_from_json(body.at("outcome")));
    if (const std::optional<std::size_t> next = queue.take()) {
      group.send_json(message->source, kTagFromScheduler, {{"cell", *next}});
    } else {
      group.send_json(message->source, kTagFromScheduler, {{"cell", -1}});
      --active;
    }
  }
}

CellOutcome train_guarded(const std::function<CellOutcome(const Cell&)>& train_cell, const Cell& cell) {
  try {
    return train_cell(cell);
  } catch (const std::exception& e) {
    CellOutcome failed;
    failed.status = CellOutcome::Status::Failed;
    failed.error = e.what();
    return failed;
  }
}

}  // namespace

std::vector<std::size_t> cell_order(const std::vector<Cell>& cells) {
  std::vector<std::size_t> order(cells.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return cells[a].cost > cells[b].cost; });
  return order;
}

nlohmann::json outcome_to_json(const CellOutcome& outcome) {
  return {{"status", status_name(outcome.status)}, {"error", outcome.error}, {"test", outcome.test}};
}

CellOutcome outcome_from_json(const nlohmann::json& j) {
  CellOutcome o;
  const std::string status = j.at("status").get<std::string>();
  for (auto s : {CellOutcome::Status::Done, CellOutcome::Status::Failed,
                 CellOutcome::Status::Interrupted, CellOutcome::Status::Skipped})
    if (status == status_name(s)) o.status = s;
  o.error = j.at("error").get<std::string>();
  o.test = j.at("test");
  return o;
}

std::vector<CellOutcome> run_cells(const Communicator& group, const std::vector<Cell>& cells,
                                   const std::function<CellOutcome(const Cell&)>& train_cell,
                                   const std::vector<bool>& runs_failed_before) {
  if (!group.is_root()) {
    // Ask, train, report with the next request, until told to stop.
    nlohmann::json request = {{"cell", -1}};
    for (;;) {
      group.send_json(0, kTagToScheduler, request);
      const int64_t cell = group.recv_json(0, kTagFromScheduler).at("cell").get<int64_t>();
      if (cell < 0) {
        group.barrier();  // sleeps until the last cell is done (MPI_Finalize might spin)
        return {};
      }
      const CellOutcome outcome = train_guarded(train_cell, cells.at(static_cast<std::size_t>(cell)));
      request = {{"cell", cell}, {"outcome", outcome_to_json(outcome)}};
    }
  }
  CellQueue queue(cells, runs_failed_before);
  std::thread scheduler;
  if (group.size() > 1) install_interrupt_handlers();  // so that serve() can say what a signal means
  if (group.size() > 1)
    scheduler = std::thread([&] {
      try {
        serve(group, queue);
      } catch (const std::exception& e) {
        std::cerr << "roadfuse: error: the cell scheduler of rank 0 failed: " << e.what() << "\n";
        abort_job(1);
      }
    });
  while (const std::optional<std::size_t> cell = queue.take())
    queue.report(*cell, train_guarded(train_cell, cells[*cell]));
  if (scheduler.joinable()) scheduler.join();
  group.barrier();
  return queue.outcomes();
}

}  // namespace roadfuse::train
