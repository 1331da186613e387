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
#include "train/core/progress.h"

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
      : cells_(cells), order_(cell_order(cells)), outcomes_(cells.size()), eta_(cells.size()),
        started_(cells.size()) {
    for (std::size_t i = 0; i < cells.size(); ++i) eta_[i].cost = cells[i].cost;
    int runs = 0;
    for (const Cell& c : cells) runs = std::max(runs, c.run + 1);
    run_failed_.assign(static_cast<std::size_t>(runs), false);
    for (std::size_t r = 0; r < runs_failed.size() && r < run_failed_.size(); ++r)
      run_failed_[r] = runs_failed[r];
    for (std::size_t i = 0; i < cells.size(); ++i)
      if (run_failed_[static_cast<std::size_t>(cells[i].run)]) eta_[i].state = EtaCell::State::dropped;
  }

  // The next cell to train, or nothing when all are handed out (or an interrupt stopped it).
  std::optional<std::size_t> take() {
    std::lock_guard lock(mutex_);
    while (!stopping_ && next_ < order_.size()) {
      const std::size_t cell = order_[next_++];
      if (run_failed_[static_cast<std::size_t>(cells_[cell].run)]) {  // stays Skipped
        eta_[cell].state = EtaCell::State::dropped;
        continue;
      }
      eta_[cell].state = EtaCell::State::running;
      started_[cell] = std::chrono::steady_clock::now();
      return cell;
    }
    return std::nullopt;
  }

  void report(std::size_t cell, CellOutcome outcome) {
    std::lock_guard lock(mutex_);
    if (outcome.status == CellOutcome::Status::Failed)
      run_failed_[static_cast<std::size_t>(cells_[cell].run)] = true;
    if (outcome.status == CellOutcome::Status::Interrupted) stopping_ = true;
    EtaCell& e = eta_[cell];
    e.state = outcome.status == CellOutcome::Status::Done ? EtaCell::State::done : EtaCell::State::dropped;
    e.measured = !cells_[cell].finished_before;
    e.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_[cell]).count();
    if (outcome.status == CellOutcome::Status::Failed)  // the run's other cells will not run
      for (std::size_t i = 0; i < cells_.size(); ++i)
        if (cells_[i].run == cells_[cell].run && eta_[i].state == EtaCell::State::pending)
          eta_[i].state = EtaCell::State::dropped;
    outcomes_[cell] = std::move(outcome);
  }

  // "<what> k/n cells done, r running, m left, ETA 1h02m (2 ranks)"
  std::string status(const std::string& what, int ranks) {
    std::lock_guard lock(mutex_);
    const auto now = std::chrono::steady_clock::now();
    std::vector<EtaCell> ordered;  // in hand-out order, running ones with their time so far
    std::size_t done = 0, running = 0, left = 0;
    for (const std::size_t i : order_) {
      EtaCell e = eta_[i];
      if (e.state == EtaCell::State::running) e.seconds = std::chrono::duration<double>(now - started_[i]).count();
      done += e.state == EtaCell::State::done;
      running += e.state == EtaCell::State::running;
      left += e.state == EtaCell::State::pending;
      ordered.push_back(e);
    }
    return what + " " + std::to_string(done) + "/" + std::to_string(done + running + left) + " cells done, " +
           std::to_string(running) + " running, " + std::to_string(left) + " left, ETA " +
           format_duration(parallel_eta_seconds(ordered, ranks)) + " (" + std::to_string(ranks) + " ranks)";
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
  std::vector<EtaCell> eta_;  // by cell, for the overall ETA
  std::vector<std::chrono::steady_clock::time_point> started_;
};

// Rank 0's scheduler thread: answers every other rank until each has been told to stop. The
// only thread of rank 0 that calls MPI meanwhile (MPI_THREAD_SERIALIZED).
void serve(const Communicator& group, CellQueue& queue, const std::string& what) {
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
    if (body.at("cell").get<int64_t>() >= 0) {
      queue.report(body.at("cell").get<std::size_t>(), outcome_from_json(body.at("outcome")));
      if (!what.empty()) std::cerr << "rank 0: " << queue.status(what, group.size()) << "\n";
    }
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
                                   const std::vector<bool>& runs_failed_before,
                                   const std::string& what) {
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
        serve(group, queue, what);
      } catch (const std::exception& e) {
        std::cerr << "roadfuse: error: the cell scheduler of rank 0 failed: " << e.what() << "\n";
        abort_job(1);
      }
    });
  const bool show = !what.empty() && group.size() > 1;
  std::optional<OverallStatus> status;
  if (show) status.emplace([&queue, &what, &group] { return queue.status(what, group.size()); });
  while (const std::optional<std::size_t> cell = queue.take()) {
    queue.report(*cell, train_guarded(train_cell, cells[*cell]));
    if (show) std::cerr << "rank 0: " << queue.status(what, group.size()) << "\n";
  }
  if (scheduler.joinable()) scheduler.join();
  group.barrier();
  return queue.outcomes();
}

}  // namespace roadfuse::train
