#include "train/runs/distributed.h"

#include <algorithm>
#include <chrono>
#include <climits>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <thread>

#ifdef ROADFUSE_WITH_MPI
#include <mpi.h>
#endif

namespace roadfuse::train {

namespace {

Communicator g_world;
Communicator g_self;
int g_ranks_on_host = 1;
bool g_initialised = false;

bool env_set(const char* name) {
  const char* v = std::getenv(name);
  return v && *v;
}

#ifdef ROADFUSE_WITH_MPI

// Waits for `request` by testing it: spinning for about a millisecond (a collective between
// ranks in step finishes within that), then sleeping between tests, up to 5 ms, so that a rank
// waiting minutes for another (a checkpoint write, a validation pass, the scheduler's last cell)
// costs no CPU. Nonblocking collectives progress in MPI_Test, so tests stay frequent.
void wait_politely(MPI_Request& request) {
  using clock = std::chrono::steady_clock;
  const auto start = clock::now();
  auto pause = std::chrono::microseconds(50);
  for (;;) {
    int done = 0;
    MPI_Test(&request, &done, MPI_STATUS_IGNORE);
    if (done) return;
    if (clock::now() - start < std::chrono::milliseconds(1)) continue;
    std::this_thread::sleep_for(pause);
    if (pause < std::chrono::milliseconds(5)) pause *= 2;
  }
}

// MPI counts are int: larger buffers go in chunks.
constexpr int64_t kChunk = INT_MAX / 2;

template <class T>
void allreduce_chunks(T* values, int64_t count, MPI_Datatype type) {
  for (int64_t begin = 0; begin < count; begin += kChunk) {
    const int n = static_cast<int>(std::min<int64_t>(kChunk, count - begin));
    MPI_Allreduce(MPI_IN_PLACE, values + begin, n, type, MPI_SUM, MPI_COMM_WORLD);
  }
}

#endif

}  // namespace

bool built_with_mpi() {
#ifdef ROADFUSE_WITH_MPI
  return true;
#else
  return false;
#endif
}

bool launched_by_mpi() {
  return built_with_mpi() &&
         (env_set("OMPI_COMM_WORLD_SIZE") || env_set("PMI_SIZE") || env_set("PMIX_RANK"));
}

const Communicator& world() { return g_world; }
const Communicator& self() { return g_self; }
int ranks_on_this_host() { return g_ranks_on_host; }

int default_threads_per_rank() {
  if (g_ranks_on_host <= 1 || env_set("ROADFUSE_THREADS")) return 0;
  const int cores = static_cast<int>(std::thread::hardware_concurrency());
  return std::max(1, cores / g_ranks_on_host);
}

std::string rank_prefix() {
  if (g_world.size() <= 1) return "";
  return "rank " + std::to_string(g_world.rank()) + "/" + std::to_string(g_world.size()) + ": ";
}

MpiSession::MpiSession(int& argc, char**& argv) {
#ifdef ROADFUSE_WITH_MPI
  if (!launched_by_mpi()) return;
  // Serialized: the cell scheduler of rank 0 runs in a thread while rank 0's main thread trains
  // without MPI calls (train/runs/cells.cpp); only one thread calls MPI at any time.
  int provided = MPI_THREAD_SINGLE;
  MPI_Init_thread(&argc, &argv, MPI_THREAD_SERIALIZED, &provided);
  g_initialised = true;
  if (provided < MPI_THREAD_SERIALIZED) {
    std::fprintf(stderr,
                 "roadfuse: error: this MPI library provides thread level %d, roadfuse needs "
                 "MPI_THREAD_SERIALIZED (%d)\n",
                 provided, MPI_THREAD_SERIALIZED);
    MPI_Abort(MPI_COMM_WORLD, 1);
  }
  MPI_Comm_rank(MPI_COMM_WORLD, &g_world.rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &g_world.size_);
  g_world.mpi_ = g_world.size_ > 1;
  MPI_Comm host;
  MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, g_world.rank_, MPI_INFO_NULL, &host);
  MPI_Comm_size(host, &g_ranks_on_host);
  MPI_Comm_free(&host);
#else
  (void)argc;
  (void)argv;
  // Started by mpirun with several ranks, each copy would train alone into the same folders.
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE"}) {
    const char* v = std::getenv(name);
    if (v && std::atoi(v) > 1) {
      std::fprintf(stderr,
                   "roadfuse: error: started as one of %s processes (%s), but this build has no MPI "
                   "(configured with -DROADFUSE_MPI=OFF): rebuild with MPI, or start one process\n",
                   v, name);
      std::exit(1);
    }
  }
#endif
}

MpiSession::~MpiSession() {
#ifdef ROADFUSE_WITH_MPI
  if (!g_initialised) return;
  // MPI_Finalize synchronises the ranks anyway; a rank done early (its shard of the test
  // scoring is rank 0's alone) waits here asleep rather than polling in there.
  g_world.barrier();
  MPI_Finalize();
#endif
}

void abort_job(int code) {
  std::fflush(stdout);
  std::fflush(stderr);
#ifdef ROADFUSE_WITH_MPI
  if (g_initialised) MPI_Abort(MPI_COMM_WORLD, code);
#endif
  std::exit(code);
}

void Communicator::barrier() const {
#ifdef ROADFUSE_WITH_MPI
  if (!mpi_) return;
  MPI_Request request;
  MPI_Ibarrier(MPI_COMM_WORLD, &request);
  wait_politely(request);
#endif
}

// The gradient sum of data parallelism: a blocking MPI_Allreduce, because the ranks arrive
// together and a large ring allreduce progresses only inside MPI calls.
void Communicator::allreduce_sum(float* values, int64_t count) const {
#ifdef ROADFUSE_WITH_MPI
  if (mpi_) allreduce_chunks(values, count, MPI_FLOAT);
#else
  (void)values, (void)count;
#endif
}

void Communicator::allreduce_sum(double* values, int64_t count) const {
#ifdef ROADFUSE_WITH_MPI
  if (mpi_) allreduce_chunks(values, count, MPI_DOUBLE);
#else
  (void)values, (void)count;
#endif
}

int Communicator::allreduce_max(int value) const {
#ifdef ROADFUSE_WITH_MPI
  if (!mpi_) return value;
  int out = value;
  MPI_Request request;
  MPI_Iallreduce(&value, &out, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD, &request);
  wait_politely(request);
  return out;
#else
  return value;
#endif
}

std::vector<uint64_t> Communicator::allgather(uint64_t value) const {
#ifdef ROADFUSE_WITH_MPI
  if (!mpi_) return {value};
  std::vector<uint64_t> out(static_cast<std::size_t>(size_));
  MPI_Request request;
  MPI_Iallgather(&value, 1, MPI_UINT64_T, out.data(), 1, MPI_UINT64_T, MPI_COMM_WORLD, &request);
  wait_politely(request);
  return out;
#else
  return {value};
#endif
}

void Communicator::broadcast(std::string& bytes, int root) const {
#ifdef ROADFUSE_WITH_MPI
  if (!mpi_) return;
  uint64_t length = bytes.size();
  MPI_Request request;
  MPI_Ibcast(&length, 1, MPI_UINT64_T, root, MPI_COMM_WORLD, &request);
  wait_politely(request);
  bytes.resize(static_cast<std::size_t>(length));
  for (uint64_t begin = 0; begin < length; begin += kChunk) {
    const int n = static_cast<int>(std::min<uint64_t>(kChunk, length - begin));
    MPI_Ibcast(bytes.data() + begin, n, MPI_CHAR, root, MPI_COMM_WORLD, &request);
    wait_politely(request);
  }
#else
  (void)bytes, (void)root;
#endif
}

void Communicator::broadcast(nlohmann::json& value, int root) const {
  if (!mpi_) return;
  std::string bytes = rank_ == root ? value.dump() : std::string();
  broadcast(bytes, root);
  if (rank_ != root) value = nlohmann::json::parse(bytes);
}

void Communicator::send_json(int dest, int tag, const nlohmann::json& message) const {
#ifdef ROADFUSE_WITH_MPI
  if (!mpi_) throw std::logic_error("send_json: no other rank to send to");
  const std::string bytes = message.dump();
  if (bytes.size() > static_cast<std::size_t>(INT_MAX))
    throw std::runtime_error("send_json: message of " + std::to_string(bytes.size()) + " bytes is too long");
  MPI_Request request;
  MPI_Isend(bytes.data(), static_cast<int>(bytes.size()), MPI_CHAR, dest, tag, MPI_COMM_WORLD,
            &request);
  wait_politely(request);
#else
  (void)dest, (void)tag, (void)message;
  throw std::logic_error("send_json: no other rank to send to");
#endif
}

#ifdef ROADFUSE_WITH_MPI
namespace {
nlohmann::json receive_probed(const MPI_Status& status, int tag) {
  int length = 0;
  MPI_Get_count(&status, MPI_CHAR, &length);
  std::string bytes(static_cast<std::size_t>(length), '\0');
  MPI_Recv(bytes.data(), length, MPI_CHAR, status.MPI_SOURCE, tag, MPI_COMM_WORLD,
           MPI_STATUS_IGNORE);
  return nlohmann::json::parse(bytes);
}
}  // namespace
#endif

nlohmann::json Communicator::recv_json(int source, int tag) const {
#ifdef ROADFUSE_WITH_MPI
  if (!mpi_) throw std::logic_error("recv_json: no other rank to receive from");
  auto pause = std::chrono::microseconds(50);
  for (;;) {
    int waiting = 0;
    MPI_Status status;
    MPI_Iprobe(source, tag, MPI_COMM_WORLD, &waiting, &status);
    if (waiting) return receive_probed(status, tag);
    std::this_thread::sleep_for(pause);
    if (pause < std::chrono::milliseconds(5)) pause *= 2;
  }
#else
  (void)source, (void)tag;
  throw std::logic_error("recv_json: no other rank to receive from");
#endif
}

std::optional<Communicator::Message> Communicator::poll_json(int tag) const {
#ifdef ROADFUSE_WITH_MPI
  if (!mpi_) return std::nullopt;
  int waiting = 0;
  MPI_Status status;
  MPI_Iprobe(MPI_ANY_SOURCE, tag, MPI_COMM_WORLD, &waiting, &status);
  if (!waiting) return std::nullopt;
  return Message{status.MPI_SOURCE, receive_probed(status, tag)};
#else
  (void)tag;
  return std::nullopt;
#endif
}

}  // namespace roadfuse::train
