#!/usr/bin/env python3
"""The tables of docs/performance.md from the result files of scripts/benchmark_learner.sh.

Usage: scripts/performance_tables.py RESULTS_DIR [--write DOC]

Prints the Markdown tables; with --write, replaces the text between the markers
<!-- performance-tables:begin --> and <!-- performance-tables:end --> of DOC with them.
"""

import argparse
import json
import pathlib
import re
import sys

BEGIN, END = "<!-- performance-tables:begin -->", "<!-- performance-tables:end -->"


def load(path):
    if not path.exists():
        sys.exit(f"performance_tables.py: {path} is missing (run scripts/benchmark_learner.sh)")
    return json.loads(path.read_text())


def medians(benchmark_file):
    """name -> the benchmark entry of its median (or of its only run)."""
    result = {}
    for entry in benchmark_file["benchmarks"]:
        name = entry.get("run_name", entry["name"])
        if entry.get("aggregate_name") == "median" or "aggregate_name" not in entry:
            result.setdefault(name, entry)
            if entry.get("aggregate_name") == "median":
                result[name] = entry
    return result


def milliseconds(entry):
    scale = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[entry["time_unit"]]
    return entry["real_time"] * scale


def find(entries, prefix, threads):
    for name, entry in entries.items():
        if name.startswith(prefix + f"/{threads}/") or name == prefix + f"/{threads}":
            return entry
    sys.exit(f"performance_tables.py: no benchmark {prefix}/{threads} in the results")


def update_table(results):
    entries = medians(load(results / "dqn_update.json"))
    rows = [
        ("cpu preset: [128, 128], batch 64, PER", "BM_DqnUpdateCpuPreset2x128Batch64Prioritized",
         "BM_NativePassesCpuPreset2x128Batch64", "BM_NativeFinishCpuPreset2x128"),
        ("[256, 256], batch 256, PER", "BM_DqnUpdateCpu2x256Prioritized", "BM_NativePassesCpu2x256",
         "BM_NativeFinishCpu2x256"),
        ("paper: [1024] x 4, batch 256, PER", "BM_DqnUpdatePaper4x1024Prioritized", "BM_NativePassesPaper4x1024",
         "BM_NativeFinishPaper4x1024"),
    ]
    lines = ["| 4-agent Double DQN update | threads | torch backend | native, BLAS products | native, libxsmm products "
             "| native speed-up | native GFLOP/s | matmul limit GFLOP/s | limit / native | native passes alone | "
             "update / passes | Adam pass alone |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, prefix, passes_name, finish_name in rows:
        for threads in (1, 2):
            torch_entry, native_entry = find(entries, prefix, threads), find(entries, prefix + "Native", threads)
            blas_ms = milliseconds(find(entries, prefix + "NativeBlas", threads))
            limit = find(entries, "BM_TorchMatmul1024", threads)["GFLOP/s"]
            torch_ms, native_ms = milliseconds(torch_entry), milliseconds(native_entry)
            passes_ms = milliseconds(find(entries, passes_name, threads))
            finish_ms = milliseconds(find(entries, finish_name, threads))
            gflops = native_entry["GFLOP/s"]
            lines.append(f"| {label} | {threads} | {torch_ms:.2f} ms | {blas_ms:.2f} ms | {native_ms:.2f} ms | "
                         f"{torch_ms / native_ms:.2f}x | {gflops:.0f} | {limit:.0f} | {limit / gflops:.2f}x | "
                         f"{passes_ms:.2f} ms | {native_ms / passes_ms:.2f}x | {finish_ms:.2f} ms |")
    return "\n".join(lines)


def gemm_runs(results):
    """(library, size, product, FLOPs, entry) of every BM_Gemm entry of gemm.json, with
    gemm_blis_skx.json's BLIS ones as library "blis (skx)". Names are
    BM_Gemm/<library>/<size>/<product>/<rows>x<cols>x<inner>."""
    entries = list(load(results / "gemm.json")["benchmarks"])
    if (results / "gemm_blis_skx.json").exists():
        for entry in load(results / "gemm_blis_skx.json")["benchmarks"]:
            entries.append(dict(entry, name=entry["name"].replace("BM_Gemm/blis/", "BM_Gemm/blis (skx)/", 1)))
    runs = []
    for entry in entries:
        _, library, size, product, dims = entry["name"].split("/")[:5]
        rows, cols, inner = (int(x) for x in dims.split("x"))
        runs.append((library, size, product, 2.0 * rows * cols * inner, entry))
    return runs


def product_rate(results, library, size):
    """GFLOP/s of `library` over every product of `size` (their FLOPs over their summed times)."""
    if not (results / "gemm.json").exists():
        return None
    flops = seconds = 0.0
    for entry_library, entry_size, _, entry_flops, entry in gemm_runs(results):
        if entry_library == library and entry_size == size:
            flops += entry_flops
            seconds += milliseconds(entry) * 1e-3
    return flops / seconds * 1e-9 if seconds > 0 else None


def gemm_table(results):
    """One agent's update products by each library, one thread: the sum of their times per size."""
    if not (results / "gemm.json").exists():
        return f"(No per-product figures in `{results}` yet: `scripts/benchmark_learner.sh --only gemm`.)"
    totals, flops, libraries, sizes, best = {}, {}, [], [], {}
    for library, size, product, product_flops, entry in gemm_runs(results):
        libraries += [library] if library not in libraries else []
        sizes += [size] if size not in sizes else []
        totals[(library, size)] = totals.get((library, size), 0.0) + milliseconds(entry) * 1e3
        flops[(library, size)] = flops.get((library, size), 0.0) + product_flops
        key = (size, product)
        rate = entry["GFLOP/s"]
        if key not in best or rate > best[key][1]:
            best[key] = (library, rate)
    lines = ["| one agent's update products, 1 thread | products | "
             + " | ".join(f"{library}" for library in libraries) + " | fastest on every product |",
             "|---|---|" + "---|" * len(libraries) + "---|"]
    for size in sizes:
        count = sum(1 for key in best if key[0] == size)
        cells = []
        for library in libraries:
            if (library, size) in totals:
                microseconds = totals[(library, size)]
                cells.append(f"{microseconds:,.0f} µs ({flops[(library, size)] / microseconds * 1e-3:.0f} GFLOP/s)")
            else:
                cells.append("not run")
        winners = sorted({best[key][0] for key in best if key[0] == size})
        lines.append(f"| {size} | {count} | " + " | ".join(cells) + f" | {', '.join(winners)} |")
    return "\n".join(lines)


def training_table(results):
    lines = ["| OMP_WAIT_POLICY | threads | marl, torch backend | marl, native, BLAS products | "
             "marl, native, libxsmm products | Python peer | peer / marl native (libxsmm) |",
             "|---|---|---|---|---|---|---|"]
    for policy in ("passive", "active"):
        entries = medians(load(results / f"training_phase_{policy}.json"))
        for threads in (1, 2):
            torch_s = find(entries, "BM_TrainingPhaseUavbs2x256Prioritized", threads)["s_per_1000_env_steps"]
            native_s = find(entries, "BM_TrainingPhaseUavbs2x256PrioritizedNative", threads)["s_per_1000_env_steps"]
            blas_s = find(entries, "BM_TrainingPhaseUavbs2x256PrioritizedNativeBlas", threads)["s_per_1000_env_steps"]
            peer_path = results / f"peer_{policy}_threads_{threads}.json"
            peer = load(peer_path)["s_per_1000_env_steps"] if peer_path.exists() else None
            peer_text = f"{peer:.1f} s" if peer is not None else "not run"
            ratio = f"{peer / native_s:.2f}x" if peer is not None else ""
            lines.append(f"| {policy.upper()} | {threads} | {torch_s:.1f} s | {blas_s:.1f} s | {native_s:.1f} s | "
                         f"{peer_text} | {ratio} |")
    return "\n".join(lines)


def end_to_end_table(results, name="end_to_end", what="training phase", marl_label="marl, native backend"):
    """marl against the Python peer, each at its fastest setting, alternating pairs."""
    if not (results / f"{name}.json").exists():
        return f"(No end-to-end pairs in `{results}` yet: `scripts/benchmark_learner.sh --only {name}`.)"
    e = load(results / f"{name}.json")
    pairs = e["pairs"]
    lines = [f"| {what}, s per 1,000 steps | best setting (of 1-2 threads x PASSIVE/ACTIVE) | "
             + " | ".join(f"pair {k + 1}" for k in range(pairs)) + " | median | spread (min-max) |",
             "|---|---|" + "---|" * pairs + "---|---|"]
    for side, label in (("marl", marl_label), ("peer", "Python peer")):
        d = e[side]
        runs = " | ".join(f"{seconds:.2f} s" for seconds in d["runs_s"])
        lines.append(f"| {label} | {d['threads']} thread{'s' if d['threads'] > 1 else ''}, {d['omp_wait_policy']} | {runs} | {d['median_s']:.2f} s | "
                     f"{d['min_s']:.2f}-{d['max_s']:.2f} s |")
    lines.append("")
    lines.insert(0, f"End to end ({what}), each side at its best, measured {e['date']} on {e['cpus']} CPUs "
                    f"(`scripts/benchmark_learner.sh --only {name}`):\n")
    lines.append(f"Peer / marl, ratio of the medians of {pairs} alternating pairs: **{e['ratio_of_medians']:.2f}x** "
                 f"(pairwise {min(p / m for p, m in zip(e['peer']['runs_s'], e['marl']['runs_s'])):.2f}-"
                 f"{max(p / m for p, m in zip(e['peer']['runs_s'], e['marl']['runs_s'])):.2f}x). "
                 "The selection runs, one per setting: "
                 + "; ".join(f"{side} " + ", ".join(f"{setting.replace('1 threads', '1 thread')} {seconds:.1f} s"
                                                    for setting, seconds in e["selection"][side].items())
                             for side in ("marl", "peer")) + ".")
    return "\n".join(lines)


def entity_table(results):
    """One update of general_cpu's entity network against the 1024^3 matmul limit, both wait policies."""
    files = {policy: results / f"entity_update_{policy}.json" for policy in ("passive", "active")}
    if not all(path.exists() for path in files.values()):
        return f"(No entity-network updates in `{results}` yet: `scripts/benchmark_learner.sh --only entity`.)"
    runs = {policy: medians(load(path)) for policy, path in files.items()}
    # The limit for its own shapes: OpenBLAS (what libtorch multiplies with) on the update's
    # products at N = 40, one thread (gemm.json), times the thread count.
    shapes_rate = product_rate(results, "blas", "entity general_cpu N=40 batch 64")
    lines = ["| entity-network update (general_cpu: E = 64, mean+max, batch 64, PER) | threads | PASSIVE | ACTIVE | "
             "GFLOP/s (faster) | matmul limit GFLOP/s | limit / update | OpenBLAS on its own products GFLOP/s | "
             "that / update |", "|---|---|---|---|---|---|---|---|---|"]
    for slots in (40, 64):
        for threads in (1, 2):
            entries = {policy: find(runs[policy], f"BM_EntityUpdateGeneralCpu/{threads}", slots)
                       for policy in runs}
            faster = min(entries, key=lambda policy: milliseconds(entries[policy]))
            limit = find(runs[faster], "BM_TorchMatmul1024", threads)["GFLOP/s"]
            gflops = entries[faster]["GFLOP/s"]
            own = shapes_rate * threads if shapes_rate is not None and slots == 40 else None
            own_cells = f"{own:.0f} | {own / gflops:.2f}x" if own is not None else "| "
            lines.append(f"| N = {slots} slots | {threads} | {milliseconds(entries['passive']):.1f} ms | "
                         f"{milliseconds(entries['active']):.1f} ms | {gflops:.0f} | {limit:.0f} | {limit / gflops:.2f}x | "
                         f"{own_cells} |")
    return "\n".join(lines)


def population_table(results):
    p = load(results / "population.json")
    one_torch, one_native = p["one_run_torch_s"], p["one_run_native_s"]
    alone = p["each_seed_alone_native_s"]
    # What two cores can do at best with the eight runs: half their time alone.
    ideal = sum(alone) / 2
    rows = [
        ("one run, torch backend (the preset as committed)", one_torch),
        ("one run, native backend", one_native),
        ("one run, native backend, no checkpoints", p["one_run_native_no_checkpoints_s"]),
        (f"seeds 1-8 alone, one after the other, native (each {min(alone):.1f}-{max(alone):.1f} s)", sum(alone)),
        ("8 seeds in one process: marl train --seeds 1-8, native", p["population_8_native_s"]),
        ("8 seeds as separate processes, 2 at a time, native", p["separate_8_native_2_at_a_time_s"]),
    ]
    lines = ["| proposed_cpu (300 episodes each, seed 1 unless said) | wall s | / one torch run | / one native run "
             "| / (seeds 1-8 alone) / 2 cores |", "|---|---|---|---|---|"]
    for label, seconds in rows:
        lines.append(f"| {label} | {seconds:.1f} | {seconds / one_torch:.2f}x | {seconds / one_native:.2f}x "
                     f"| {seconds / ideal:.2f}x |")
    return "\n".join(lines)


def wait_policy_table(results):
    runs = load(results / "wait_policy.json")
    settings = ["OMP_WAIT_POLICY=PASSIVE", "GOMP_SPINCOUNT=10000", "OMP_WAIT_POLICY=ACTIVE"]
    rows = [("cpu preset, torch", "BM_DqnUpdateCpuPreset2x128Batch64Prioritized"),
            ("cpu preset, native", "BM_DqnUpdateCpuPreset2x128Batch64PrioritizedNative"),
            ("[256, 256], torch", "BM_DqnUpdateCpu2x256Prioritized"),
            ("[256, 256], native", "BM_DqnUpdateCpu2x256PrioritizedNative")]
    header = " | ".join(f"{setting.split('=')[1] if 'POLICY' in setting else setting}, other core {busy}"
                        for busy in ("idle", "busy") for setting in settings)
    lines = [f"| 2-thread update | {header} |", "|---" * 7 + "|"]
    for label, prefix in rows:
        cells = []
        for busy in ("idle", "busy"):
            for setting in settings:
                entries = medians(runs[f"{setting}_{busy}"])
                cells.append(f"{milliseconds(find(entries, prefix, 2)):.2f} ms")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", type=pathlib.Path)
    parser.add_argument("--write", type=pathlib.Path, metavar="DOC")
    args = parser.parse_args()
    machine = load(args.results / "dqn_update.json")["context"]
    header = (f"Measured {machine['date'][:10]} on {machine['num_cpus']} CPUs at {machine['mhz_per_cpu']} MHz "
              f"(`{args.results}`).")
    tables = "\n\n".join([header, gemm_table(args.results), update_table(args.results), training_table(args.results),
                          population_table(args.results), wait_policy_table(args.results), end_to_end_table(args.results),
                          entity_table(args.results),
                          end_to_end_table(args.results, "entity_end_to_end", "general_cpu training phase (entity network)",
                                           "marl, torch backend")])
    if not args.write:
        print(tables)
        return
    text = args.write.read_text()
    pattern = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.S)
    if not pattern.search(text):
        sys.exit(f"performance_tables.py: {args.write} has no {BEGIN} ... {END} markers")
    args.write.write_text(pattern.sub(lambda _: f"{BEGIN}\n{tables}\n{END}", text))


if __name__ == "__main__":
    main()
