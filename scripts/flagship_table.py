#!/usr/bin/env python3
"""The flagship targets per cell from a sweep's results.csv (docs/reproducing.md, "The flagship grid").

For each (N, threshold) cell: how many training seeds of the learner reached full association in
their final greedy evaluation, the learner's and the planner's mean slots to full association
over the seeds that got there, their ratio, the paper's figure where it gives one, and whether
the issue's target holds (every seed full, slots no more than the paper's, within 1.5x of the
planner). Reads only the standard library.

    scripts/flagship_table.py docs/results/flagship_cpu.csv [MORE.csv ...] [--learner proposed_cpu] [--reference planner]
    scripts/flagship_table.py docs/results/flagship_cpu.csv docs/results/ranking_cpu.csv --ranking

Several files are read as one (for a learner of another sweep on the same seeds and cells).
With --ranking, every method of the files is ranked per cell instead (the cells that every
method ran): by the seeds that reached full association, then the mean connection, then the
mean slots; the connection's 95% interval is a percentile bootstrap over the training seeds.
"""
import argparse
import csv
import math
import random
import sys
from collections import defaultdict

# The paper's slots to full association (Fig. 11), where its text gives them.
PAPER_SLOTS = {(20, -4.4): 9.0, (40, -4.4): 16.0, (40, 10.0): 23.0}


def preset_of(row):
    return row["run"].split("__")[0]


def number(text):
    try:
        value = float(text)
    except (TypeError, ValueError):
        return math.nan
    return value


def bootstrap_interval(values, resamples=2000, seed=0):
    """95% percentile bootstrap interval of the mean (a fixed seed: the table is reproducible)."""
    if len(values) < 2:
        return values[0], values[0]
    generator = random.Random(seed)
    means = sorted(sum(generator.choice(values) for _ in values) / len(values) for _ in range(resamples))
    return means[int(0.025 * resamples)], means[int(0.975 * resamples) - 1]


def print_ranking(cells):
    print("| N | threshold, dB | rank | method | seeds with full association | connection %, mean [95% CI] "
          "| slots to full (seeds full) |")
    print("|---|---|---|---|---|---|---|")
    methods = max(len(cells[cell]) for cell in cells)
    for cell in sorted(cells):
        if len(cells[cell]) < max(2, methods):
            continue  # a cell that not every method ran
        entries = []
        for method, runs in cells[cell].items():
            full = [r for r in runs if number(r["full_association_mean"]) == 1.0]
            connection = [100.0 * number(r["connection_ratio_mean"]) for r in runs]
            slots = [number(r["steps_to_full_mean"]) for r in full]
            mean_slots = sum(slots) / len(slots) if slots else math.nan
            entries.append((method, len(full), len(runs), sum(connection) / len(connection),
                            bootstrap_interval(connection), mean_slots))
        entries.sort(key=lambda e: (-e[1] / e[2], -e[3], e[5] if not math.isnan(e[5]) else math.inf))
        for rank, (method, full, seeds, connection, (low, high), slots) in enumerate(entries, 1):
            slots_text = f"{slots:.1f}" if not math.isnan(slots) else "-"
            print(f"| {cell[0]} | {cell[1]:g} | {rank} | {method} | {full} of {seeds} | "
                  f"{connection:.1f} [{low:.1f}, {high:.1f}] | {slots_text} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", help="sweeps' results.csv files")
    parser.add_argument("--learner", default="proposed_cpu", help="preset (run name prefix) of the learner")
    parser.add_argument("--reference", default="planner", help="preset of the reference for the 1.5x target")
    parser.add_argument("--ranking", action="store_true", help="rank every method per cell instead")
    args = parser.parse_args()
    needed = ("run", "scenario.users.count", "scenario.channel.sinr_threshold_db", "full_association_mean",
              "steps_to_full_mean", "connection_ratio_mean")
    rows = []
    for path in args.results:
        try:
            with open(path, newline="") as handle:
                file_rows = list(csv.DictReader(handle))
        except OSError as error:
            sys.exit(f"flagship_table: {path}: {error.strerror}")
        if not file_rows or any(column not in file_rows[0] for column in needed):
            sys.exit(f"flagship_table: {path}: needs the columns {', '.join(needed)}")
        rows += file_rows

    cells = defaultdict(lambda: defaultdict(list))
    for row in rows:
        cell = (int(row["scenario.users.count"]), float(row["scenario.channel.sinr_threshold_db"]))
        cells[cell][preset_of(row)].append(row)
    if args.ranking:
        print_ranking(cells)
        return

    print(f"| N | threshold, dB | seeds with full association | {args.learner} slots | {args.reference} slots "
          "| ratio | paper's slots | connection % | target met |")
    print("|---|---|---|---|---|---|---|---|---|")
    for cell in sorted(cells):
        learner, reference = cells[cell].get(args.learner, []), cells[cell].get(args.reference, [])
        if not learner or not reference:
            continue
        full = sum(number(r["full_association_mean"]) == 1.0 for r in learner)
        slots = [number(r["steps_to_full_mean"]) for r in learner if number(r["full_association_mean"]) == 1.0]
        reference_slots = [number(r["steps_to_full_mean"]) for r in reference
                           if number(r["full_association_mean"]) == 1.0]
        mean = sum(slots) / len(slots) if slots else math.nan
        reference_mean = sum(reference_slots) / len(reference_slots) if reference_slots else math.nan
        ratio = mean / reference_mean if slots and reference_slots else math.nan
        paper = PAPER_SLOTS.get(cell)
        connection = 100.0 * sum(number(r["connection_ratio_mean"]) for r in learner) / len(learner)
        met = full == len(learner) and ratio <= 1.5 and (paper is None or mean <= paper)
        print(f"| {cell[0]} | {cell[1]:g} | {full} of {len(learner)} | {mean:.1f} | {reference_mean:.1f} | "
              f"{ratio:.2f} | {paper if paper is not None else '-'} | {connection:.1f} | {'yes' if met else 'no'} |")


if __name__ == "__main__":
    main()
