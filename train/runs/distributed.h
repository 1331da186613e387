#pragma once
// The process's place in an MPI job, behind one small interface so that nothing else includes
// <mpi.h> and a build without MPI (-DROADFUSE_MPI=OFF) has the same code with one rank.
//
// Started plainly, roadfuse is one process exactly as before: MPI is initialised only when a
// launcher (mpirun, srun) started us, seen from its environment, so a plain run neither pays for
// MPI_Init nor prints anything of it. world() then has size 1 and every collective is a no-op.
//
// Two uses (docs/SCALING.md):
//   - cells: `cv` and `ablate` spread their (config, fold) cells over the ranks
//     (train/runs/cells.h); each rank trains a cell alone, on self().
//   - data parallelism: `train` splits each batch over world() and sums the gradients.
// Waits that can be long (a reply of the cell scheduler, the end of a phase) sleep between tests
// instead of spinning as MPI's blocking calls do, so that an idle rank leaves its core to the
// ranks that still train on the same host.
#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace roadfuse::train {

// A group of ranks: the whole job (world()) or this process alone (self()).
class Communicator {
 public:
  int rank() const { return rank_; }
  int size() const { return size_; }
  bool is_root() const { return rank_ == 0; }

  // Every rank waits until all have arrived (sleeping, not spinning).
  void barrier() const;
  // In place: every rank ends with the element-wise sum over ranks, the same bits on each.
  void allreduce_sum(float* values, int64_t count) const;
  void allreduce_sum(double* values, int64_t count) const;
  int allreduce_max(int value) const;
  // Every rank's value, in rank order.
  std::vector<uint64_t> allgather(uint64_t value) const;
  // `bytes` of rank `root` on every rank (any length).
  void broadcast(std::string& bytes, int root = 0) const;
  void broadcast(nlohmann::json& value, int root = 0) const;

  // Small JSON messages between two ranks (the cell scheduler). recv waits, sleeping.
  void send_json(int dest, int tag, const nlohmann::json& message) const;
  nlohmann::json recv_json(int source, int tag) const;
  struct Message {
    int source = -1;
    nlohmann::json body;
  };
  // A message with `tag` from any rank if one is waiting, else nothing (never waits).
  std::optional<Message> poll_json(int tag) const;

 private:
  friend const Communicator& world();
  friend const Communicator& self();
  friend class MpiSession;
  int rank_ = 0, size_ = 1;
  bool mpi_ = false;  // false: this process alone, no MPI calls at all
};

// The job (size 1 when not started by an MPI launcher or built without MPI).
const Communicator& world();
// This process alone, whatever the job: the communicator of a cell trained by one rank.
const Communicator& self();

// True when an MPI launcher started this process (OMPI_COMM_WORLD_SIZE, PMI_SIZE or PMIX_RANK in
// the environment) and the build has MPI.
bool launched_by_mpi();
// True when this build can run under MPI.
bool built_with_mpi();
// How many ranks of the job run on this host (1 without MPI), for the default thread count.
int ranks_on_this_host();
// The thread count a rank takes by default: 0 (nn::set_num_threads' own default: $ROADFUSE_THREADS,
// else all cores) unless several ranks share this host and $ROADFUSE_THREADS is unset; then the
// host's cores / its ranks, at least 1.
int default_threads_per_rank();

// Initialises MPI when launched_by_mpi() (else nothing) and finalises it when destroyed.
class MpiSession {
 public:
  MpiSession(int& argc, char**& argv);
  ~MpiSession();
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;
};

// Ends every rank of the job with `code` (MPI_Abort); plain std::exit without MPI. For an error
// seen by one rank while the others may wait in a collective for it.
[[noreturn]] void abort_job(int code);

// "rank 1/4: " under MPI with more than one rank, "" otherwise: prefixes a rank's messages.
std::string rank_prefix();

}  // namespace roadfuse::train
