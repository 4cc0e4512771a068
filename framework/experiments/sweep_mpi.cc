// The MPI sweep (sweep_mpi.h): rank 0 plans and hands out runs, every rank trains them.
//
// Messages (all on MPI_COMM_WORLD, between rank 0 and one other rank):
//   Request  rank -> 0   no payload: one of its slots is free
//   Assign   0 -> rank   2 ints: {run index, resume}, or {-1, 0} when no run is left
//   Result   rank -> 0   text "<run> <exit code> <finished> <interrupted>\n<error line>"
//   Stop     rank -> 0   1 int: the signal that asked this rank to stop (SIGTERM, SIGINT); it
//                        asks for nothing more, and rank 0 hands out no run after it
//   Release  0 -> rank   1 int: the exit status, once every rank's runs have ended
// MPI preserves the order of messages between two ranks, so rank 0 knows a rank is done once
// it was told that no run is left and every run it was given has reported back.

#define OMPI_SKIP_MPICXX 1  // the C API only
#define MPICH_SKIP_MPICXX 1
#include "framework/experiments/sweep_mpi.h"
#include "framework/core/compute_threads.h"

#include <mpi.h>
#include <sched.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <deque>
#include <fmt/format.h>
#include <map>
#include <optional>
#include <sstream>
#include <thread>
#include <vector>

#include "framework/core/error.h"
#include "framework/core/folder_lock.h"
#include "framework/core/io.h"
#include "framework/core/stop_signal.h"

namespace marl {
namespace fs = std::filesystem;

namespace {

enum Tag : int { kRequest = 1, kAssign = 2, kResult = 3, kRelease = 4, kStop = 5 };
constexpr int kRoot = 0;

// Every MPI call below aborts the job when it fails (MPI_ERRORS_ARE_FATAL, the default
// handler of MPI_COMM_WORLD), so their return codes need no checks.

// OpenMPI's blocking calls spin on a core while they wait. A rank whose runs have ended may
// wait for hours for the others', and the cores belong to the training processes, so every
// wait polls with short sleeps instead.
void wait_politely(MPI_Request& request, std::chrono::milliseconds pause) {
  int done = 0;
  while (true) {
    MPI_Test(&request, &done, MPI_STATUS_IGNORE);
    if (done) return;
    std::this_thread::sleep_for(pause);
  }
}

std::string host_name() {
  char name[256] = {};
  ::gethostname(name, sizeof(name) - 1);
  return name;
}

// Gathers every rank's error (empty: none) on rank 0, which prints them, once when every rank
// failed the same way; returns on every rank whether all succeeded.
bool all_ranks_succeeded(const std::string& error, int rank, int ranks) {
  const std::chrono::milliseconds pause(5);
  int length = static_cast<int>(error.size());
  std::vector<int> lengths(rank == kRoot ? ranks : 0);
  MPI_Request request;
  MPI_Igather(&length, 1, MPI_INT, lengths.data(), 1, MPI_INT, kRoot, MPI_COMM_WORLD, &request);
  wait_politely(request, pause);
  std::vector<int> offsets(lengths.size(), 0);
  for (std::size_t r = 1; r < lengths.size(); ++r) offsets[r] = offsets[r - 1] + lengths[r - 1];
  std::string all(rank == kRoot ? static_cast<std::size_t>(offsets.back() + lengths.back()) : 0, '\0');
  MPI_Igatherv(error.data(), length, MPI_CHAR, all.data(), lengths.data(), offsets.data(), MPI_CHAR, kRoot,
               MPI_COMM_WORLD, &request);
  wait_politely(request, pause);
  int ok = 1;
  if (rank == kRoot) {
    std::map<std::string, std::vector<int>> ranks_by_error;
    for (int r = 0; r < ranks; ++r)
      if (lengths[r] > 0) ranks_by_error[all.substr(offsets[r], lengths[r])].push_back(r);
    ok = ranks_by_error.empty();
    for (const auto& [message, where] : ranks_by_error) {
      std::string names;
      for (int r : where) names += (names.empty() ? "" : ", ") + std::to_string(r);
      if (static_cast<int>(where.size()) == ranks) std::fprintf(stderr, "marl: error: %s\n", message.c_str());
      else std::fprintf(stderr, "marl: error: rank%s %s: %s\n", where.size() > 1 ? "s" : "", names.c_str(), message.c_str());
    }
  }
  MPI_Ibcast(&ok, 1, MPI_INT, kRoot, MPI_COMM_WORLD, &request);
  wait_politely(request, pause);
  return ok != 0;
}

void broadcast_text(std::string& text, int rank) {
  std::uint64_t size = text.size();
  MPI_Request request;
  MPI_Ibcast(&size, 1, MPI_UINT64_T, kRoot, MPI_COMM_WORLD, &request);
  wait_politely(request, std::chrono::milliseconds(5));
  if (rank != kRoot) text.assign(size, '\0');
  MPI_Ibcast(text.data(), static_cast<int>(size), MPI_CHAR, kRoot, MPI_COMM_WORLD, &request);
  wait_politely(request, std::chrono::milliseconds(5));
}

// FNV-1a over what defines each run, so that ranks which expanded the sweep file differently
// (another version of it, or of a preset, on another machine) are caught before training.
std::string sweep_fingerprint(const Sweep& sweep) {
  std::uint64_t hash = 1469598103934665603ull;
  auto add = [&](const std::string& text) {
    for (unsigned char c : text) hash = (hash ^ c) * 1099511628211ull;
    hash = (hash ^ 0xFF) * 1099511628211ull;  // separator
  };
  for (const auto& run : sweep.runs) {
    add(run.name);
    add(run.config);
    for (const auto& set : run.overrides) add(set);
    add(run.run_dir.string());
  }
  return fmt::format("{} runs in {}, fingerprint {:016x}", sweep.runs.size(), sweep.folder.string(), hash);
}

// The cores this rank's runs may use: its CPU affinity, shared with the other ranks on the
// same machine whose affinity overlaps it (all of them under `--bind-to none`, none when
// mpirun binds each rank to its own cores).
int cores_for_this_rank(int rank) {
  cpu_set_t mine;
  CPU_ZERO(&mine);
  if (::sched_getaffinity(0, sizeof(mine), &mine) != 0) return usable_cores();
  MPI_Comm node;
  MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, rank, MPI_INFO_NULL, &node);
  int node_ranks = 1;
  MPI_Comm_size(node, &node_ranks);
  std::vector<cpu_set_t> masks(static_cast<std::size_t>(node_ranks));
  MPI_Request request;
  MPI_Iallgather(&mine, sizeof(cpu_set_t), MPI_BYTE, masks.data(), sizeof(cpu_set_t), MPI_BYTE, node, &request);
  wait_politely(request, std::chrono::milliseconds(5));
  MPI_Comm_free(&node);
  int sharers = 0;
  for (auto& other : masks) {
    cpu_set_t both;
    CPU_AND(&both, &mine, &other);
    if (CPU_COUNT(&both) > 0) ++sharers;
  }
  return std::max(1, CPU_COUNT(&mine) / std::max(1, sharers));
}

std::string encode_result(const SweepTaskResult& result) {
  return fmt::format("{} {} {} {}\n{}", result.run, result.exit_code, result.finished ? 1 : 0,
                     result.interrupted ? 1 : 0, result.error);
}

SweepTaskResult decode_result(const std::string& text, const Sweep& sweep, int from) {
  std::istringstream in(text);
  SweepTaskResult result;
  int finished = 0, interrupted = 0;
  if (!(in >> result.run >> result.exit_code >> finished >> interrupted) || result.run >= sweep.runs.size())
    throw Error(fmt::format("sweep: malformed result from rank {}: '{}'", from, text.substr(0, 80)));
  result.finished = finished != 0;
  result.interrupted = interrupted != 0;
  in.ignore(1);
  std::getline(in, result.error, '\0');
  return result;
}

std::string receive_text(const MPI_Status& probed) {
  int count = 0;
  MPI_Get_count(&probed, MPI_CHAR, &count);
  std::string text(static_cast<std::size_t>(count), '\0');
  MPI_Recv(text.data(), count, MPI_CHAR, probed.MPI_SOURCE, probed.MPI_TAG, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
  return text;
}

void announce(const Sweep& sweep, const SweepTask& task, int rank) {
  std::fprintf(stderr, "sweep %s: rank %d: %s %s\n", sweep.name.c_str(), rank, task.resume ? "resuming" : "starting",
               sweep.runs[task.run].name.c_str());
}

// Rank 0: hands out the plan's tasks to itself and to the ranks that ask, until every task has
// ended; returns the outcome. After a stop request (rank 0's own signal, or a rank's Stop) it
// hands out nothing more: the runs not started stay pending, the running ones stop resumably
// where the signal reached them, and the same sweep command continues them all.
SweepOutcome coordinate(const Sweep& sweep, const SweepPlan& plan, SweepRunPool& pool, int ranks) {
  SweepOutcome outcome;
  outcome.skipped = plan.skipped;
  outcome.retrained = plan.retrained;
  outcome.completed_per_rank.assign(static_cast<std::size_t>(ranks), 0);
  std::deque<SweepTask> queue(plan.tasks.begin(), plan.tasks.end());
  struct RankState {
    int running = 0;
    bool told_no_more = false;
    bool done = false;
  };
  std::vector<RankState> state(static_cast<std::size_t>(ranks));
  int ranks_working = ranks - 1;
  const auto stop = [&](int signal_number, int where) {
    if (outcome.stop_signal != 0) return;
    outcome.stop_signal = signal_number;
    std::fprintf(stderr, "sweep %s: rank %d was asked to stop (%s): %zu run(s) not started stay pending\n",
                 sweep.name.c_str(), where, stop_signal_name(signal_number), queue.size());
    queue.clear();
  };
  while (!(queue.empty() && pool.idle() && ranks_working == 0)) {
    if (const int signal_number = stop_requested(); signal_number != 0) stop(signal_number, kRoot);
    bool progressed = false;
    while (auto result = pool.wait(/*block=*/false)) {
      note_task_result(outcome, sweep, *result, kRoot);
      progressed = true;
    }
    while (!queue.empty() && !pool.full()) {
      announce(sweep, queue.front(), kRoot);
      pool.start(queue.front());
      queue.pop_front();
      progressed = true;
    }
    for (int flag = 1; flag;) {
      MPI_Status status;
      MPI_Iprobe(MPI_ANY_SOURCE, MPI_ANY_TAG, MPI_COMM_WORLD, &flag, &status);
      if (!flag) break;
      progressed = true;
      const int from = status.MPI_SOURCE;
      RankState& rank = state.at(static_cast<std::size_t>(from));
      if (status.MPI_TAG == kRequest) {
        MPI_Recv(nullptr, 0, MPI_INT, from, kRequest, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        int reply[2] = {-1, 0};
        if (!queue.empty()) {
          reply[0] = static_cast<int>(queue.front().run);
          reply[1] = queue.front().resume ? 1 : 0;
          announce(sweep, queue.front(), from);
          queue.pop_front();
          ++rank.running;
        } else {
          rank.told_no_more = true;
        }
        MPI_Send(reply, 2, MPI_INT, from, kAssign, MPI_COMM_WORLD);
      } else if (status.MPI_TAG == kResult) {
        SweepTaskResult result = decode_result(receive_text(status), sweep, from);
        --rank.running;
        // Rank 0 gathers the results from the run folder, so it must see the run finished too.
        if (result.finished && run_status(sweep.runs[result.run].run_dir) != RunStatus::Finished) {
          result.finished = false;
          result.error = "rank " + std::to_string(from) + " finished it, but rank 0 does not see a finished run in " +
                         fs::absolute(sweep.runs[result.run].run_dir).string();
        }
        note_task_result(outcome, sweep, result, from);
      } else if (status.MPI_TAG == kStop) {
        int signal_number = 0;
        MPI_Recv(&signal_number, 1, MPI_INT, from, kStop, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        rank.told_no_more = true;  // it asks for nothing more
        stop(signal_number, from);
      } else {
        throw Error(fmt::format("sweep: unexpected message (tag {}) from rank {}", status.MPI_TAG, from));
      }
      if (rank.told_no_more && rank.running == 0 && !rank.done) {
        rank.done = true;
        --ranks_working;
      }
    }
    if (!progressed) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return outcome;
}

// Every other rank: asks for a run whenever a slot is free, trains it, reports how it ended.
// Once asked to stop (the pool forwards the signal to the runs), it tells rank 0 and asks for
// nothing more.
void work(const Sweep& sweep, SweepRunPool& pool) {
  bool no_more = false;
  while (true) {
    if (const int signal_number = stop_requested(); signal_number != 0 && !no_more) {
      MPI_Send(&signal_number, 1, MPI_INT, kRoot, kStop, MPI_COMM_WORLD);
      no_more = true;
    }
    while (!no_more && !pool.full()) {
      MPI_Send(nullptr, 0, MPI_INT, kRoot, kRequest, MPI_COMM_WORLD);
      int reply[2] = {-1, 0};
      MPI_Request request;
      MPI_Irecv(reply, 2, MPI_INT, kRoot, kAssign, MPI_COMM_WORLD, &request);
      wait_politely(request, std::chrono::milliseconds(1));
      if (reply[0] < 0) {
        no_more = true;
      } else {
        if (static_cast<std::size_t>(reply[0]) >= sweep.runs.size())
          throw Error(fmt::format("sweep: rank 0 assigned run {} of a sweep of {}", reply[0], sweep.runs.size()));
        pool.start({static_cast<std::size_t>(reply[0]), reply[1] != 0});
      }
    }
    if (pool.idle()) return;
    if (const auto result = pool.wait(/*block=*/true)) {
      const std::string text = encode_result(*result);
      MPI_Send(text.data(), static_cast<int>(text.size()), MPI_CHAR, kRoot, kResult, MPI_COMM_WORLD);
    }
  }
}

}  // namespace

int run_sweep_across_ranks(const std::string& sweep_file, const fs::path& folder, const SweepOptions& options,
                           const SweepFinish& finish) {
  // Launched by the environment's check (mpi_ranks_from_environment() > 1), before any thread
  // of ours exists; main.cc's re-execution for OMP_WAIT_POLICY happened before this, in the
  // same process, so the launcher sees one process per rank.
  MPI_Init(nullptr, nullptr);
  int rank = 0, ranks = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &ranks);
  const int expected = mpi_ranks_from_environment();
  if (ranks != expected) {
    // E.g. MPICH's mpiexec starting a marl built with OpenMPI: each process would be a world of
    // its own and train every run.
    char version[MPI_MAX_LIBRARY_VERSION_STRING] = {};
    int length = 0;
    MPI_Get_library_version(version, &length);
    std::string library(version, static_cast<std::size_t>(length));
    library = library.substr(0, library.find_first_of(",\n"));
    std::fprintf(stderr,
                 "marl: error: this process is one of %d started by an MPI launcher, but MPI_Init reports %d rank(s): "
                 "the launcher does not belong to the MPI marl is built with (%s); start it with that MPI's mpirun\n",
                 expected, ranks, library.c_str());
    MPI_Finalize();
    return 1;
  }
  const fs::path check_file_name = ".mpi_ranks_check";
  int status = 1;
  try {
    // Every rank expands and validates the sweep (it needs the runs' commands).
    Sweep sweep;
    std::string error;
    try {
      sweep = load_sweep(sweep_file, folder);
    } catch (const std::exception& e) {
      error = e.what();
    }
    if (!all_ranks_succeeded(error, rank, ranks)) {
      MPI_Finalize();
      return 1;
    }

    // Rank 0 plans (moving stale runs aside) and leaves a check file in the sweep folder that
    // every rank must see: the run folders are shared through the filesystem.
    SweepPlan plan;
    std::optional<FolderLock> lock;  // rank 0 holds the sweep folder's lock; the runs' trainers hold theirs
    std::string fingerprint = sweep_fingerprint(sweep);
    std::string check = fmt::format("written by rank 0 on {}, pid {}, at {}", host_name(), ::getpid(),
                                    std::chrono::steady_clock::now().time_since_epoch().count());
    if (rank == kRoot) {
      try {
        lock.emplace(sweep.folder, "a sweep (marl sweep under mpirun)");
        plan = plan_sweep(sweep);
        write_file_atomically(sweep.folder / check_file_name, check);
      } catch (const std::exception& e) {
        error = e.what();
      }
    }
    if (!all_ranks_succeeded(error, rank, ranks)) {
      MPI_Finalize();
      return 1;
    }
    const std::string mine = fingerprint;
    broadcast_text(fingerprint, rank);
    broadcast_text(check, rank);
    if (rank != kRoot) {
      const fs::path seen = fs::absolute(sweep.folder / check_file_name);
      std::string found;
      try {
        found = read_text_file(seen);
      } catch (const std::exception&) {
      }
      if (mine != fingerprint) {
        error = fmt::format("on {}, the sweep file expands to {}, but on rank 0 to {}: every rank must see the same "
                            "sweep file and presets", host_name(), mine, fingerprint);
      } else if (found.empty()) {
        error = fmt::format(
            "on {}, {} does not exist: every rank trains into the sweep folder and rank 0 reads the runs back, so "
            "the sweep folder (--out, else [sweep] out_dir) must be on a filesystem all ranks share (NFS, Lustre, ...), "
            "and every rank must start in the same working directory (mpirun --wdir DIR) when it is relative",
            host_name(), seen.string());
      } else if (found != check) {
        error = fmt::format("on {}, {} holds '{}', not what rank 0 just wrote ('{}'): this rank sees another folder "
                            "than rank 0 (the folder must be shared), or another sweep is using it",
                            host_name(), seen.string(), found, check);
      }
    }
    const bool shared = all_ranks_succeeded(error, rank, ranks);
    if (rank == kRoot) fs::remove(sweep.folder / check_file_name);
    if (!shared) {
      MPI_Finalize();
      return 1;
    }

    SweepOptions rank_options = options;
    if (rank_options.cores <= 0) rank_options.cores = cores_for_this_rank(rank);
    SweepRunPool pool(sweep, rank_options);
    if (rank == kRoot) {
      std::fprintf(stderr, "sweep %s: %zu run(s) to train (%d already finished) across %d ranks, %d at a time each\n",
                   sweep.name.c_str(), plan.tasks.size(), plan.skipped, ranks, std::max(1, options.jobs));
      const SweepOutcome outcome = coordinate(sweep, plan, pool, ranks);
      try {
        status = finish(sweep, outcome);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "marl: error: %s\n", e.what());
        status = 1;
      }
      for (int r = 1; r < ranks; ++r) MPI_Send(&status, 1, MPI_INT, r, kRelease, MPI_COMM_WORLD);
    } else {
      work(sweep, pool);
      MPI_Request request;
      MPI_Irecv(&status, 1, MPI_INT, kRoot, kRelease, MPI_COMM_WORLD, &request);
      wait_politely(request, std::chrono::milliseconds(20));
    }
  } catch (const std::exception& e) {
    // The others wait for this rank's messages: end the whole job (the runs' child processes
    // die with their ranks; finished run folders stay).
    std::fprintf(stderr, "marl: error: rank %d: %s\n", rank, e.what());
    MPI_Abort(MPI_COMM_WORLD, 1);
  }
  MPI_Finalize();
  return status;
}

}  // namespace marl
