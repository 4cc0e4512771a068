#pragma once
// A sweep across MPI ranks: `mpirun -np K marl sweep SWEEP.toml [--jobs J]` (built when CMake
// finds MPI; the MPI C API stays inside sweep_mpi.cc).
//
// Every rank loads and validates the sweep file. Rank 0 alone plans it (skip, resume, retrain
// stale runs: plan_sweep, as the local pool does) and keeps the queue of runs to train; every
// rank, rank 0 included, asks for a run whenever one of its J slots is free, trains it in a
// child `marl train` process (SweepRunPool, the local pool's path) and reports how it ended.
// Ranks that finish early get more runs. When every run has ended, rank 0 alone writes
// results.csv, results.sqlite and marl_eval.json and prints the summary, so no two processes
// ever write the results store.
//
// The output folder: the children write the run folders and rank 0 reads them back, so the
// sweep folder must be one folder that every rank sees (trivially so on one machine; a shared
// filesystem such as NFS or Lustre on a cluster, with every rank started in the same working
// directory when paths are relative). Before any run starts, rank 0 writes a check file there
// that every other rank must read back, so a folder that is not shared is an error, not a
// sweep whose results are scattered over nodes. Only run indices, exit codes and error lines
// travel over MPI.
//
// A killed rank takes its runs' child processes with it (they die with their parent), and
// mpirun ends the other ranks; finished run folders stay, so rerunning the sweep skips them.

#include <filesystem>
#include <functional>
#include <string>

#include "framework/experiments/sweep.h"

namespace marl {

// Run on rank 0 once every run has ended (writes the results and prints the summary); what it
// returns becomes the exit status of every rank.
using SweepFinish = std::function<int(const Sweep&, const SweepOutcome&)>;

// Initialises MPI, trains the sweep across the ranks and finalises MPI; returns this rank's
// exit status. `folder` is load_sweep's (`marl sweep --out DIR`; empty: the file's out_dir and
// name); every rank must be given the same. Errors in the sweep file or the setup are printed
// by rank 0 (once, naming the ranks they happened on) and every rank returns 1.
int run_sweep_across_ranks(const std::string& sweep_file, const std::filesystem::path& folder,
                           const SweepOptions& options, const SweepFinish& finish);

}  // namespace marl
