#!/usr/bin/python3
"""Plots of marl runs: training curves and greedy-evaluation curves, as PNG files.

    scripts/plot.py RUN_DIR [RUN_DIR ...] [--out DIR]
    scripts/plot.py PARENT_DIR              # every run folder below it

Runs whose resolved configs differ only in run.seed/run.name are one group: the figure shows
their mean with a band (mean +- one standard error over seeds). Figures go to DIR (default:
<first argument>/plots).
"""
import argparse
import csv
import json
import math
import os
import sys
import tomllib
import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def find_runs(paths):
    runs = []
    for path in paths:
        if os.path.isfile(os.path.join(path, "config.toml")):
            runs.append(path)
            continue
        for root, dirs, files in os.walk(path):
            # Folders a sweep kept aside after their preset changed are not results.
            dirs[:] = [d for d in dirs if ".stale" not in d]
            if "config.toml" in files and "train.csv" in files:
                runs.append(root)
    return sorted(set(runs))


def read_csv(path):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def column(rows, name):
    values = []
    for row in rows:
        text = row.get(name, "")
        values.append(float(text) if text not in ("", None) else math.nan)
    return np.array(values, dtype=float)


def group_key(config):
    config = json.loads(json.dumps(config))
    config.get("run", {}).pop("seed", None)
    config.get("run", {}).pop("name", None)
    config.get("trainer", {}).pop("progress", None)
    return json.dumps(config, sort_keys=True)


def flatten(table, prefix=""):
    items = {}
    for key, value in table.items():
        full = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            items.update(flatten(value, full))
        else:
            items[full] = json.dumps(value)
    return items


IGNORED_KEYS = {"run.name", "run.seed", "run.description", "trainer.progress", "trainer.threads"}


def make_labeller(groups):
    """Labels that name each group by its preset and the keys in which the groups differ."""
    flat = {key: flatten(members[0][1]) for key, members in groups.items()}
    differing = set()
    for a in flat.values():
        for b in flat.values():
            differing |= {k for k in set(a) | set(b) if a.get(k) != b.get(k)}
    differing -= IGNORED_KEYS
    # Keys that only say which algorithm it is are covered by the preset name.
    differing = {k for k in differing if not k.startswith("algo.") and not k.startswith("trainer.")}

    def label(key):
        members = groups[key]
        names = sorted({c.get("run", {}).get("name", "") for _, c in members})
        common = os.path.commonprefix(names).rstrip("_-") or members[0][1].get("algo", {}).get("name", "?")
        common = common.split("__")[0]
        extras = [f"{k.split('.')[-1]}={json.loads(flat[key][k]) if k in flat[key] else '-'}" for k in sorted(differing)]
        seeds = len(members)
        return f"{common} {' '.join(extras)} ({seeds} seed{'s' if seeds > 1 else ''})".replace("  ", " ")

    return label


def smooth(values, window):
    if window <= 1 or len(values) < window:
        return values
    kernel = np.ones(window) / window
    padded = np.concatenate([np.full(window - 1, values[0]), values])
    return np.convolve(padded, kernel, mode="valid")


def band(ax, x, curves, label):
    curves = np.array(curves, dtype=float)
    with warnings.catch_warnings():
        # Columns where every run is undefined (steps_to_full before any success) stay NaN.
        warnings.simplefilter("ignore", category=RuntimeWarning)
        mean = np.nanmean(curves, axis=0)
    line, = ax.plot(x, mean, label=label)
    if curves.shape[0] > 1:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=RuntimeWarning)
            error = np.nanstd(curves, axis=0, ddof=1) / math.sqrt(curves.shape[0])
        ax.fill_between(x, mean - error, mean + error, alpha=0.25, color=line.get_color())


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("paths", nargs="+")
    parser.add_argument("--out", default=None)
    parser.add_argument("--smooth", type=int, default=0, help="moving-average window (default: episodes / 50)")
    parser.add_argument("--where", action="append", default=[], metavar="KEY=VALUE",
                        help="only runs whose resolved config has this value, e.g. "
                             "scenario.channel.sinr_threshold_db=-4.4 (repeatable)")
    args = parser.parse_args()
    runs = find_runs(args.paths)
    if not runs:
        sys.exit(f"plot.py: no run folder (with config.toml and train.csv) under {' '.join(args.paths)}")
    out = args.out or os.path.join(args.paths[0], "plots")
    os.makedirs(out, exist_ok=True)

    def matches(config):
        flat = flatten(config)
        for condition in args.where:
            key, _, wanted = condition.partition("=")
            if key not in flat:
                return False
            have = json.loads(flat[key])
            try:
                if float(have) != float(wanted):
                    return False
            except (TypeError, ValueError):
                if str(have) != wanted:
                    return False
        return True

    groups = {}
    for run in runs:
        with open(os.path.join(run, "config.toml"), "rb") as handle:
            config = tomllib.load(handle)
        if matches(config):
            groups.setdefault(group_key(config), []).append((run, config))
    if not groups:
        sys.exit("plot.py: no run matches " + " ".join(args.where))

    group_label = make_labeller(groups)
    written = []
    # Training return per episode (Fig. 8 style), smoothed, with a band over seeds.
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for key, members in groups.items():
        curves, length = [], None
        for run, _config in members:
            rows = read_csv(os.path.join(run, "train.csv"))
            if not rows:
                continue
            values = column(rows, "return")
            window = args.smooth or max(1, len(values) // 50)
            curves.append(smooth(values, window))
            length = len(values) if length is None else min(length, len(values))
        if curves:
            if length > 1:
                band(ax, np.arange(1, length + 1), [c[:length] for c in curves], group_label(key))
    ax.set_xlabel("training episode")
    ax.set_ylabel("return per agent (smoothed)")
    ax.set_title("Training return")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.legend(*ax.get_legend_handles_labels(), loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=1, fontsize=8)
    path = os.path.join(out, "training_return.png")
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    written.append(path)

    # Greedy evaluation metrics over training.
    metrics = ["return", "connection_ratio", "steps_to_full", "avg_power_w", "optimal_rate", "balanced_steps"]
    present = []
    histories = {}
    for key, members in groups.items():
        histories[key] = []
        for run, _config in members:
            path = os.path.join(run, "eval_history.json")
            if os.path.exists(path):
                with open(path) as handle:
                    histories[key].append(json.load(handle))
    for metric in metrics:
        if any(metric in entry for runs_of in histories.values() for history in runs_of for entry in history):
            present.append(metric)
    if present:
        fig, axes = plt.subplots(1, len(present), figsize=(4.2 * len(present), 3.8), squeeze=False)
        for ax, metric in zip(axes[0], present):
            for key, runs_of in histories.items():
                if not runs_of:
                    continue
                length = min(len(h) for h in runs_of)
                x = [runs_of[0][i]["train_episode"] for i in range(length)]
                curves = [[(h[i].get(metric) if h[i].get(metric) is not None else math.nan) for i in range(length)] for h in runs_of]
                if length == 1:
                    # A baseline evaluated once (it does not learn): a dashed reference level.
                    values = [c[0] for c in curves if not math.isnan(c[0])]
                    if values:
                        ax.axhline(float(np.mean(values)), linestyle="--", linewidth=1.2, label=group_label(key),
                                   color=next(ax._get_lines.prop_cycler)["color"])
                    continue
                band(ax, x, curves, group_label(key))
            ax.set_xlabel("training episode")
            ax.set_title(f"greedy {metric}")
            ax.grid(alpha=0.3)
        handles, labels = axes[0][0].get_legend_handles_labels()
        fig.tight_layout()
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=2, fontsize=8)
        path = os.path.join(out, "eval_metrics.png")
        fig.savefig(path, dpi=120, bbox_inches="tight")
        plt.close(fig)
        written.append(path)
    for path in written:
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
