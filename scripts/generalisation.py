#!/usr/bin/python3
"""Evaluates trained uavbs runs on held-out layouts at several user counts, and tabulates them.

Every run folder under the given sweep folders (trained policies and the baselines alike) is
evaluated greedily with `marl eval RUN --set ...` on the same held-out layouts: for each N of
--users, the layouts of evaluation seeds --seed .. --seed + --episodes - 1 with exactly N users
(users.count_range = [N, N]; users.max_count raised to N where N exceeds what the run was
trained with, which only networks that take other sizes accept). The run's own SINR threshold
and every other scenario setting stay as it was trained. Results go to each run folder
(generalisation/N<N>_seed<S>.json, marl eval's per-episode records) and, aggregated per method,
threshold and N, to a CSV:

  method, threshold_db, users, runs, episodes,
  full_rate, full_rate_low, full_rate_high        fraction of episodes that served every user,
  slots, slots_low, slots_high                    mean slots to full association, over the
                                                  episodes that got there,
  slots_horizon, slots_horizon_low, slots_horizon_high
                                                  the same with an episode that never completes
                                                  counted as the horizon,
  connection, error                               mean connection ratio; why a method could not
                                                  be evaluated (blank when it was)

Intervals are 95% percentile-bootstrap intervals of the mean, resampling training runs and then
each run's episodes (two levels, so that the spread across training seeds counts), from a
generator seeded with --bootstrap-seed.

  scripts/generalisation.py runs/sweeps/general_cpu runs/sweeps/general_baselines_cpu \\
      --users 20 28 40 50 --episodes 200 --seed 7000000 --out docs/results/general_cpu.csv

--thresholds T ... evaluates only the runs at those SINR thresholds (one table per selection:
the bootstrap's draws follow the cells evaluated). --set scenario.KEY=VALUE (with --tag)
changes the scenario of every evaluation further, as the walls of Scenario 2
(configs/uavbs/walls.toml) do for docs/results/general_walls_cpu.csv.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import json
import math
import random
import subprocess
import sys
import tomllib
from pathlib import Path

FIELDS = ["method", "threshold_db", "users", "runs", "episodes",
          "full_rate", "full_rate_low", "full_rate_high",
          "slots", "slots_low", "slots_high",
          "slots_horizon", "slots_horizon_low", "slots_horizon_high",
          "connection", "error"]


def run_folders(sweeps: list[Path]) -> list[tuple[Path, Path]]:
    """(sweep folder, run folder) of every run under the sweep folders."""
    runs = []
    for sweep in sweeps:
        if not sweep.is_dir():
            sys.exit(f"generalisation.py: {sweep} is not a folder")
        # A sweep folder keeps its runs under runs/; a folder of run folders holds them itself.
        found = sorted(p.parent for pattern in ("*/config.toml", "runs/*/config.toml") for p in sweep.glob(pattern))
        if not found:
            sys.exit(f"generalisation.py: {sweep} holds no run folders (no */config.toml)")
        runs.extend((sweep, run) for run in found)
    return runs


def run_settings(run: Path) -> dict:
    config = tomllib.loads((run / "config.toml").read_text())
    scenario = config.get("scenario", {})
    if scenario.get("name", "uavbs") != "uavbs":
        sys.exit(f"generalisation.py: {run} is a {scenario.get('name')} run; this script evaluates uavbs runs")
    users = scenario.get("users", {})
    return {"method": config["run"]["name"],
            "threshold_db": float(scenario["channel"]["sinr_threshold_db"]),
            "max_count": int(users["max_count"]),
            "horizon": int(scenario["episode"]["max_steps"])}


def evaluate_all(marl: str, run: Path, settings: dict, users: list[int], episodes: int, seed: int,
                 reuse: bool, extra: tuple[list[str], str]) -> dict[int, dict]:
    """One run at every N, one after the other (marl eval holds the run folder's lock)."""
    return {n: evaluate(marl, run, settings, n, episodes, seed, reuse, extra) for n in users}


def evaluate(marl: str, run: Path, settings: dict, users: int, episodes: int, seed: int, reuse: bool = False,
             extra: tuple[list[str], str] = ([], "")) -> dict:
    sets_extra, tag = extra
    out = Path("generalisation") / f"N{users}_seed{seed}{tag}.json"
    sets = ['scenario.users.layout="per_episode"', f"scenario.users.count_range=[{users},{users}]",
            f"scenario.users.max_count={max(settings['max_count'], users)}"] + sets_extra
    if reuse and (run / out).exists():
        earlier = json.loads((run / out).read_text())
        if earlier.get("scenario_overrides") == sets and earlier.get("eval_episodes") == episodes:
            return earlier
    command = [marl, "eval", str(run), "--episodes", str(episodes), "--seed", str(seed), "--out", str(out)]
    for item in sets:
        command += ["--set", item]
    (run / "generalisation").mkdir(exist_ok=True)
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        lines = [line for line in (done.stdout + done.stderr).splitlines() if line.strip()]
        # The run's name in place of its path, so that the table reads the same wherever the runs are.
        message = lines[-1].replace(str(run), run.name) if lines else f"marl eval exited with {done.returncode}"
        return {"error": message}
    return json.loads((run / out).read_text())


def bootstrap(groups: list[list[float]], rng: random.Random, resamples: int) -> tuple[float, float, float]:
    """Mean of every value, and a two-level percentile bootstrap interval (groups, then values)."""
    values = [v for group in groups for v in group]
    if not values:
        return math.nan, math.nan, math.nan
    mean = sum(values) / len(values)
    groups = [g for g in groups if g]
    means = []
    for _ in range(resamples):
        total, count = 0.0, 0
        for _ in groups:
            group = groups[rng.randrange(len(groups))]
            for _ in group:
                total += group[rng.randrange(len(group))]
                count += 1
        means.append(total / count)
    means.sort()
    return mean, means[int(0.025 * (resamples - 1))], means[int(math.ceil(0.975 * (resamples - 1)))]


def write_markdown(path: Path, rows: list[dict], args: argparse.Namespace) -> None:
    """One table per threshold: a row per method, a column per N (fully served %, slots)."""
    def interval(row, name, scale=1.0, digits=1):
        if isinstance(row[name], float) and math.isnan(row[name]):
            return "-"
        return (f"{scale * row[name]:.{digits}f} [{scale * row[name + '_low']:.{digits}f}, "
                f"{scale * row[name + '_high']:.{digits}f}]")
    lines = [f"Held-out layouts: evaluation seeds {args.seed} to {args.seed + args.episodes - 1} at each N, "
             f"greedy; 95% two-level bootstrap intervals (training runs, then episodes). Written by "
             f"scripts/generalisation.py" + (f" with {' '.join(args.set)}" if args.set else "") + ".", ""]
    for threshold in sorted({r["threshold_db"] for r in rows}):
        here = [r for r in rows if r["threshold_db"] == threshold]
        users = sorted({r["users"] for r in here})
        cbba = {r["users"]: r for r in here if r["method"] == "cbba"}
        lines += [f"SINR threshold {threshold:g} dB: episodes fully served (%), and slots to full association "
                  f"over those episodes (x CBBA's)", "",
                  "| method | runs | " + " | ".join(f"N = {n}" for n in users) + " |",
                  "|---|---|" + "---|" * len(users)]
        for method in sorted({r["method"] for r in here}):
            cells, runs = [], 0
            for n in users:
                row = next((r for r in here if r["method"] == method and r["users"] == n), None)
                if row is None or row["runs"] == 0:
                    cells.append("refused by marl eval (the CSV says why)" if row and row["error"] else "-")
                    continue
                runs = max(runs, row["runs"])
                ratio = ""
                if n in cbba and not math.isnan(row["slots"]) and cbba[n]["slots"] > 0:
                    ratio = f" ({row['slots'] / cbba[n]['slots']:.2f}x)"
                cells.append(f"{interval(row, 'full_rate', 100.0)}; {interval(row, 'slots', 1.0, 2)}{ratio}")
            lines.append(f"| {method} | {runs} | " + " | ".join(cells) + " |")
        lines.append("")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))


def draw_figure(path: Path, rows: list[dict], args: argparse.Namespace) -> None:
    """Slots to full association (over the episodes that got there) against N, with intervals."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    thresholds = sorted({r["threshold_db"] for r in rows})
    figure, axes = plt.subplots(1, len(thresholds), figsize=(5.5 * len(thresholds), 4.2), squeeze=False)
    for axis, threshold in zip(axes[0], thresholds):
        for method in sorted({r["method"] for r in rows}):
            here = sorted((r for r in rows if r["method"] == method and r["threshold_db"] == threshold
                           and r["runs"] > 0 and not math.isnan(r["slots"])), key=lambda r: r["users"])
            if not here:
                continue
            n = [r["users"] for r in here]
            axis.errorbar(n, [r["slots"] for r in here],
                          yerr=[[r["slots"] - r["slots_low"] for r in here], [r["slots_high"] - r["slots"] for r in here]],
                          marker="o", capsize=3, label=method)
        axis.set_title(f"SINR threshold {threshold:g} dB, held-out layouts")
        axis.set_xlabel("users N")
        axis.set_ylabel("slots to full association (episodes that got there)")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweeps", nargs="+", type=Path, help="sweep folders whose run folders to evaluate")
    parser.add_argument("--users", nargs="+", type=int, default=[20, 28, 40], help="user counts N to evaluate at")
    parser.add_argument("--episodes", type=int, default=200, help="held-out layouts per N")
    parser.add_argument("--seed", type=int, default=7000000, help="first evaluation seed (its layouts are held out)")
    parser.add_argument("--marl", default="build/marl", help="the marl binary")
    parser.add_argument("--jobs", type=int, default=2, help="evaluations at once")
    parser.add_argument("--bootstrap-seed", type=int, default=1)
    parser.add_argument("--resamples", type=int, default=2000)
    parser.add_argument("--out", type=Path, required=True, help="the CSV to write")
    parser.add_argument("--markdown", type=Path, help="also write the table as markdown, with each method's slots "
                                                         "over CBBA's (method cbba) on the same layouts")
    parser.add_argument("--figure", type=Path, help="also draw slots to full association against N, one line per "
                                                       "method and threshold with its 95%% interval (PNG, matplotlib)")
    parser.add_argument("--set", action="append", default=[], metavar="scenario.KEY=VALUE",
                        help="a further scenario setting for every evaluation (repeatable), such as the walls of "
                             "Scenario 2; needs --tag")
    parser.add_argument("--tag", default="", help="names the results files of evaluations with --set")
    parser.add_argument("--reuse", action="store_true",
                        help="take a run's earlier results file for the same N, seed and episodes instead of "
                             "evaluating it again (after a checkpoint changed, leave this off)")
    parser.add_argument("--thresholds", nargs="+", type=float,
                        help="evaluate only the runs at these SINR thresholds (dB); the bootstrap's draws follow "
                             "the cells evaluated, so a table is regenerated by the same selection")
    parser.add_argument("--method-from", choices=["run", "sweep"], default="run",
                        help="a row's method: the run's [run] name, or the name of the sweep folder it is in")
    args = parser.parse_args()
    if args.episodes < 1 or any(n < 1 for n in args.users):
        sys.exit("generalisation.py: --episodes and every --users value must be positive")
    if args.set and not args.tag:
        sys.exit("generalisation.py: --set needs --tag, which keeps its results files apart from the others")
    if any(not item.startswith("scenario.") for item in args.set):
        sys.exit("generalisation.py: --set takes scenario.KEY=VALUE settings only")

    found = run_folders(args.sweeps)
    settings = {run: run_settings(run) for _, run in found}
    if args.thresholds:
        found = [(sweep, run) for sweep, run in found
                 if any(abs(settings[run]["threshold_db"] - t) < 1e-9 for t in args.thresholds)]
        if not found:
            sys.exit(f"generalisation.py: no run at the thresholds {args.thresholds}")
    runs = [run for _, run in found]
    if args.method_from == "sweep":
        for sweep, run in found:
            settings[run]["method"] = sweep.name
    results: dict[tuple[Path, int], dict] = {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = {pool.submit(evaluate_all, args.marl, run, settings[run], args.users, args.episodes, args.seed,
                               args.reuse, (args.set, f"_{args.tag}" if args.tag else "")): run
                   for run in runs}
        for done, future in enumerate(concurrent.futures.as_completed(futures), 1):
            run = futures[future]
            for n, result in future.result().items():
                results[(run, n)] = result
                print(f"[{done}/{len(runs)}] {run.name} N={n}: {result.get('error', 'ok')}", flush=True)

    rng = random.Random(args.bootstrap_seed)
    cells: dict[tuple[str, float, int], list[tuple[Path, dict]]] = {}
    for (run, n), result in results.items():
        s = settings[run]
        cells.setdefault((s["method"], s["threshold_db"], n), []).append((run, result))
    rows = []
    for (method, threshold, n), unordered in sorted(cells.items()):
        # In run order, whatever order the evaluations finished in: the bootstrap's draws follow it.
        entries = sorted(unordered, key=lambda entry: str(entry[0]))
        errors = sorted({r["error"] for _, r in entries if "error" in r})
        good = [(run, r) for run, r in entries if "error" not in r]
        row = {"method": method, "threshold_db": threshold, "users": n, "runs": len(good),
               "episodes": sum(len(r["episodes"]) for _, r in good), "error": "; ".join(errors)}
        full = [[float(e["full_association"]) for e in r["episodes"]] for _, r in good]
        slots = [[float(e["steps_to_full"]) for e in r["episodes"] if e["steps_to_full"] is not None] for _, r in good]
        horizon = [[float(e["steps_to_full"]) if e["steps_to_full"] is not None else float(settings[run]["horizon"])
                    for e in r["episodes"]] for run, r in good]
        connection = [[float(e["connection_ratio"]) for e in r["episodes"]] for _, r in good]
        for name, groups in (("full_rate", full), ("slots", slots), ("slots_horizon", horizon)):
            mean, low, high = bootstrap(groups, rng, args.resamples)
            row[name], row[f"{name}_low"], row[f"{name}_high"] = mean, low, high
        row["connection"] = bootstrap(connection, rng, 1)[0]
        rows.append(row)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=FIELDS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.4f}" if isinstance(v, float) and not math.isnan(v) else ("" if isinstance(v, float) else v))
                             for k, v in row.items()})
    print(f"wrote {len(rows)} rows to {args.out}")
    if args.markdown:
        write_markdown(args.markdown, rows, args)
        print(f"wrote {args.markdown}")
    if args.figure:
        draw_figure(args.figure, rows, args)
        print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
