#!/usr/bin/python3
"""Plots of marl runs as PNG files: training curves, greedy-evaluation curves and, for uavbs
runs, the seed paper's evaluation figures.

    scripts/plot.py RUN_DIR [RUN_DIR ...] [--out DIR]
    scripts/plot.py PARENT_DIR              # every run folder below it (a sweep folder)

Runs whose resolved configs differ only in run.seed/run.name are one group. With
--average-over KEY (repeatable) runs that also differ in KEY are one group, so that each curve is
averaged over those conditions as well as the seeds, as the paper's Fig. 9 averages its
learning rates over SINR thresholds and user counts; the per-condition uavbs figures are then
left out. Figures go to DIR (default: <first argument>/plots):

  training_return.png    training return per episode (Fig. 8), band: mean +- one standard error over seeds
  eval_metrics.png       greedy evaluations over training, same band
  fig10_cumulative_association.png   users served after each slot in the final evaluation, one
                         panel per user count and SINR threshold; band: 95% bootstrap CI over
                         training seeds (a single seed: over its evaluation episodes)
  fig11_steps_to_full.png            slots to full association, with the share of evaluation
                         episodes that served every user; error bars as above
  fig12_power_before_after.png       average power over the mission window and while active,
                         before training (the untrained policy's evaluation, trainer.eval_at_start;
                         without it the first evaluation, named on the axis) and after it (final)
  fig13_trajectories_<group>.png     3D UAV paths around the building in the first episode of the
                         final evaluation (eval_trace.json of the group's first seed)
  fig14_action_timeline_<group>.png  per slot and UAV: move direction or association (failed
                         requests marked), and the users served per slot

    scripts/plot.py --aggregates DIR [--proposed METHOD] [--out DIR2]

draws the figures of Agarwal et al. (2021) from the files `marl report SWEEP --aggregate --out
DIR` writes, one set per normalised score (<score> in the names):

  aggregate_intervals_<score>.png         IQM, median, mean and optimality gap per method, with
                                          their stratified bootstrap intervals
  performance_profile_<score>.png         the fraction of runs x tasks above tau, with bands
  probability_of_improvement_<score>.png  P(row > column) for every pair of methods, and
                                          P(METHOD > other) with intervals (--proposed; default:
                                          the method with the highest IQM)
  sample_efficiency_<score>.png           the IQM at each evaluation point over training, with
                                          bands (a method evaluated once: a dashed level)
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


# Keys that do not make two runs different experiments: their names, seeds, descriptions, and
# what `marl train --resume` also allows to change (the progress display and the compute
# threads, which a sweep's pool sets per run from the cores it has).
IGNORED_KEYS = {"run.name", "run.seed", "run.description", "trainer.progress", "trainer.progress_interval_s",
                "trainer.threads"}


def group_key(config, averaged=()):
    """Runs with equal keys are seeds of one experiment (plotted as one line with a band)."""
    config = json.loads(json.dumps(config))
    for dotted in IGNORED_KEYS | set(averaged):
        *tables, key = dotted.split(".")
        table = config
        for name in tables:
            table = table.get(name, {}) if isinstance(table, dict) else {}
        if isinstance(table, dict):
            table.pop(key, None)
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


def make_labeller(groups, averaged=()):
    """Labels that name each group by its preset and the keys in which the groups differ."""
    flat = {key: flatten(members[0][1]) for key, members in groups.items()}
    differing = set()
    for a in flat.values():
        for b in flat.values():
            differing |= {k for k in set(a) | set(b) if a.get(k) != b.get(k)}
    differing -= IGNORED_KEYS | set(averaged)
    # Keys that only say which algorithm it is are covered by the preset name (when the groups
    # are of one algorithm, its settings are what tells them apart).
    algorithms = {members[0][1].get("algo", {}).get("name") for members in groups.values()}
    if len(algorithms) > 1:
        differing = {k for k in differing if not k.startswith("algo.") and not k.startswith("trainer.")}

    def label(key):
        members = groups[key]
        names = sorted({c.get("run", {}).get("name", "") for _, c in members})
        common = os.path.commonprefix(names).rstrip("_-") or members[0][1].get("algo", {}).get("name", "?")
        common = common.split("__")[0]
        extras = [f"{k.split('.')[-1]}={json.loads(flat[key][k]) if k in flat[key] else '-'}" for k in sorted(differing)]
        seeds = len(members)
        unit = "run" if averaged else "seed"
        return f"{common} {' '.join(extras)} ({seeds} {unit}{'s' if seeds > 1 else ''})".replace("  ", " ")

    return label


def smooth(values, window):
    if window <= 1 or len(values) < window:
        return values
    kernel = np.ones(window) / window
    padded = np.concatenate([np.full(window - 1, values[0]), values])
    return np.convolve(padded, kernel, mode="valid")


def bootstrap_ci(values, resamples=2000, seed=0):
    """95% percentile bootstrap interval of the mean (NaN values left out)."""
    values = np.asarray([v for v in values if v is not None and not math.isnan(v)], dtype=float)
    if values.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(values.mean())
    if values.size == 1 or np.all(values == values[0]):
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, values.size, size=(resamples, values.size))].mean(axis=1)
    return mean, float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))


def band(ax, x, curves, label):
    curves = np.array(curves, dtype=float)
    with warnings.catch_warnings():
        # Columns where every run is undefined (steps_to_full before any success) stay NaN.
        warnings.simplefilter("ignore", category=RuntimeWarning)
        mean = np.nanmean(curves, axis=0)
    # Markers when points are few, so that an isolated defined value (steps_to_full) shows.
    line, = ax.plot(x, mean, label=label, marker="o" if len(x) <= 30 else None, markersize=3)
    if curves.shape[0] > 1:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=RuntimeWarning)
            error = np.nanstd(curves, axis=0, ddof=1) / math.sqrt(curves.shape[0])
        ax.fill_between(x, mean - error, mean + error, alpha=0.25, color=line.get_color())


def read_json(path):
    if not os.path.exists(path):
        return None
    with open(path) as handle:
        return json.load(handle)


def numbers(values):
    return np.array([math.nan if v is None else float(v) for v in values], dtype=float)


THRESHOLD_PRESETS = {"qpsk": -4.4, "16qam": 4.2, "64qam": 10.0}


def uavbs_panel(config):
    """(users, threshold dB) of a uavbs run, from its resolved config."""
    scenario = config.get("scenario", {})
    users = scenario.get("users", {}).get("count")
    channel = scenario.get("channel", {})
    threshold = THRESHOLD_PRESETS.get(channel.get("sinr_threshold", ""), channel.get("sinr_threshold_db"))
    return users, threshold


def panel_title(panel):
    users, threshold = panel
    return f"N = {users}, threshold {threshold:g} dB"


def method_labeller(groups):
    """Labels naming each group's method (its preset's run name) and the keys in which groups
    differ, other than the panel keys (user count, threshold) and the seed."""
    flat = {key: flatten(members[0][1]) for key, members in groups.items()}
    differing = set()
    for a in flat.values():
        for b in flat.values():
            differing |= {k for k in set(a) | set(b) if a.get(k) != b.get(k)}
    differing -= IGNORED_KEYS
    differing -= {"scenario.users.count", "scenario.channel.sinr_threshold_db", "scenario.channel.sinr_threshold"}
    differing = {k for k in differing if not k.startswith("algo.") and not k.startswith("trainer.")
                 and not k.startswith("scenario.reward.")}

    def label(key):
        config = groups[key][0][1]
        name = config.get("run", {}).get("name", "") or config.get("algo", {}).get("name", "?")
        extras = [f"{k.split('.')[-1]}={json.loads(flat[key][k]) if k in flat[key] else '-'}" for k in sorted(differing)]
        return " ".join([name] + extras)

    return label


def seed_band(per_run, single_low=None, single_high=None):
    """Mean over runs and a 95% bootstrap CI over runs, slot by slot; with one run, the run's own
    interval (over its evaluation episodes) when given."""
    curves = np.array(per_run, dtype=float)
    if curves.shape[0] == 1 and single_low is not None:
        return curves[0], numbers(single_low), numbers(single_high)
    stats = [bootstrap_ci(curves[:, k]) for k in range(curves.shape[1])]
    return (np.array([m for m, _, _ in stats]), np.array([lo for _, lo, _ in stats]),
            np.array([hi for _, _, hi in stats]))


def save(fig, path, written):
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    written.append(path)


def safe_name(text):
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text).strip("_")[:80] or "run"


def plot_cumulative_association(uavbs, label, out, written):
    """Fig. 10: users served after each slot of the final evaluation."""
    panels = sorted({panel for panel, _ in uavbs.values()}, key=lambda p: (p[0] or 0, p[1] or 0))
    data = {}
    for key, (panel, members) in uavbs.items():
        runs = [(run, read_json(os.path.join(run, "summary.json")) or {}) for run, _ in members]
        series = [s.get("final_eval_series", {}).get("served_cumulative") for _, s in runs]
        series = [x for x in series if x and x.get("mean")]
        if series:
            data[key] = (panel, series)
    if not data:
        return
    user_counts = sorted({p[0] for p in panels}, key=lambda u: u or 0)
    thresholds = sorted({p[1] for p in panels}, key=lambda t: t if t is not None else 0)
    rows, columns = len(user_counts), len(thresholds)
    fig, axes = plt.subplots(rows, columns, figsize=(5.2 * columns, 3.9 * rows), squeeze=False)
    for panel in panels:
        ax = axes[user_counts.index(panel[0])][thresholds.index(panel[1])]
        for key, (p, series) in sorted(data.items(), key=lambda item: label(item[0])):
            if p != panel:
                continue
            length = max(len(x["mean"]) for x in series)
            # Runs with shorter horizons keep their final value, as episodes do.
            per_run = [np.concatenate([numbers(x["mean"]), np.full(length - len(x["mean"]), numbers(x["mean"])[-1])])
                       for x in series]
            mean, low, high = seed_band(per_run, series[0]["ci95_low"], series[0]["ci95_high"])
            slots = np.arange(1, length + 1)
            line, = ax.plot(slots, mean, label=f"{label(key)} ({len(series)} seed{'s' if len(series) > 1 else ''})")
            ax.fill_between(slots, low, high, alpha=0.2, color=line.get_color())
        if panel[0]:
            ax.axhline(panel[0], color="grey", linestyle=":", linewidth=1)
        ax.set_title(panel_title(panel))
        ax.set_ylim(bottom=0)
        ax.set_xlabel("slot")
        ax.set_ylabel("users served (cumulative)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    for r, users in enumerate(user_counts):
        for c, threshold in enumerate(thresholds):
            if (users, threshold) not in panels:
                axes[r][c].axis("off")
    fig.suptitle("Cumulative association per slot, final greedy evaluation (Fig. 10)\n"
                 "band: 95% bootstrap CI over training seeds (one seed: over its evaluation episodes)", fontsize=10)
    fig.tight_layout()
    save(fig, os.path.join(out, "fig10_cumulative_association.png"), written)


def final_metric(summary, metric):
    stats = (summary or {}).get("final_eval", {}).get(metric) or {}
    return stats.get("mean"), stats.get("ci95_low"), stats.get("ci95_high")


def per_group_metric(members, metric):
    """Mean over seeds of a final-evaluation metric, its 95% CI over seeds (one seed: over its
    evaluation episodes) and the number of seeds where it was defined."""
    summaries = [read_json(os.path.join(run, "summary.json")) for run, _ in members]
    values = [final_metric(s, metric) for s in summaries]
    means = [m for m, _, _ in values if m is not None]
    if not means:
        return math.nan, math.nan, math.nan, 0
    if len(means) == 1:
        m, lo, hi = next(v for v in values if v[0] is not None)
        return m, (lo if lo is not None else m), (hi if hi is not None else m), 1
    mean, lo, hi = bootstrap_ci(means)
    return mean, lo, hi, len(means)


def grouped_bars(ax, categories, series_labels, values, lows, highs):
    """Bars per category (x) and series (colour) with asymmetric error bars."""
    width = min(0.8 / max(1, len(series_labels)), 0.3)
    bars = []
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, name in enumerate(series_labels):
        x = np.arange(len(categories)) + (j - (len(series_labels) - 1) / 2) * width
        v = np.array(values[j], dtype=float)
        shown = ~np.isnan(v)  # no bar (and no error bar) where the value is undefined
        err = np.array([np.nan_to_num(v - np.array(lows[j], dtype=float)), np.nan_to_num(np.array(highs[j], dtype=float) - v)])
        ax.bar(x[shown], v[shown], width * 0.92, yerr=np.clip(err[:, shown], 0, None), capsize=2, label=name,
               color=colours[j % len(colours)])
        bars.append((x, None))
    ax.set_xticks(np.arange(len(categories)), categories, fontsize=8)
    return bars, width


def plot_steps_to_full(uavbs, label, out, written):
    """Fig. 11: slots to full association per method and threshold, one panel per user count."""
    user_counts = sorted({panel[0] for panel, _ in uavbs.values()}, key=lambda u: u or 0)
    thresholds = sorted({panel[1] for panel, _ in uavbs.values()}, key=lambda t: t if t is not None else 0)
    methods = sorted({label(key) for key in uavbs})
    if not any(per_group_metric(members, "steps_to_full")[3] or per_group_metric(members, "full_association")[3]
               for _, members in uavbs.values()):
        return
    fig, axes = plt.subplots(1, len(user_counts), figsize=(max(6, 1.1 * len(methods) * len(thresholds)) * len(user_counts) / 1.5 + 2, 4.4), squeeze=False)
    for ax, users in zip(axes[0], user_counts):
        values, lows, highs, success = [], [], [], []
        for method in methods:
            v, lo, hi, ok = [], [], [], []
            for threshold in thresholds:
                members = next((m for k, (p, m) in uavbs.items() if p == (users, threshold) and label(k) == method), None)
                mean, low, high, defined = per_group_metric(members, "steps_to_full") if members else (math.nan,) * 4
                rate = per_group_metric(members, "full_association")[0] if members else math.nan
                if members and math.isnan(rate):
                    # Runs from before full_association: the share of episodes where steps_to_full was defined.
                    shares = [((read_json(os.path.join(run, "summary.json")) or {}).get("final_eval", {})
                               .get("steps_to_full", {}) or {}).get("defined") for run, _ in members]
                    shares = [x for x in shares if x is not None]
                    rate = float(np.mean(shares)) if shares else math.nan
                v.append(mean)
                lo.append(low)
                hi.append(high)
                ok.append((rate, defined if members else 0, len(members) if members else 0))
            values.append(v)
            lows.append(lo)
            highs.append(hi)
            success.append(ok)
        bars, width = grouped_bars(ax, [f"{t:g} dB" for t in thresholds], methods, values, lows, highs)
        for j, (x, _) in enumerate(bars):
            for i, xi in enumerate(x):
                rate, defined, seeds = success[j][i]
                if not math.isnan(rate):
                    top = values[j][i] if not math.isnan(values[j][i]) else 0.0
                    top = max(top, highs[j][i] if not math.isnan(highs[j][i]) else top)
                    ax.text(xi, top + 0.5, f"{100 * rate:.0f}% ({defined}/{seeds})", ha="center", va="bottom",
                            fontsize=6, rotation=90)
        if users:
            ax.set_title(f"N = {users}")
        ax.set_ylabel("slots to full association")
        ax.set_xlabel("SINR threshold")
        ax.grid(alpha=0.3, axis="y")
        ax.margins(y=0.25)
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.suptitle("Slots to full association, final greedy evaluation (Fig. 11); mean over the episodes that served "
                 "everyone;\nlabel: share of evaluation episodes that did (seeds with such an episode / seeds); error bars: 95% "
                 "bootstrap CI over those seeds (one seed: over its episodes)",
                 fontsize=9)
    fig.tight_layout()
    save(fig, os.path.join(out, "fig11_steps_to_full.png"), written)


def plot_power_before_after(uavbs, label, out, written):
    """Fig. 12: average power of the UAVs before and after training."""
    keys = sorted(uavbs, key=lambda k: (label(k), uavbs[k][0][0] or 0, uavbs[k][0][1] or 0))
    categories, before_kind = [], set()
    rows = {"avg_power_w": ([], [], [], [], [], []), "avg_power_active_w": ([], [], [], [], [], [])}
    for key in keys:
        panel, members = uavbs[key]
        histories = [read_json(os.path.join(run, "eval_history.json")) or [] for run, _ in members]
        histories = [h for h in histories if h]
        if not histories:
            continue
        categories.append(f"{label(key)}\nN={panel[0]}, {panel[1]:g} dB" if panel[0] else label(key))
        for metric, (b, blo, bhi, a, alo, ahi) in rows.items():
            firsts = [h[0].get(metric) for h in histories if len(h) > 1]
            lasts = [h[-1].get(metric) for h in histories]
            before_kind.update("untrained" if h[0].get("train_episode") == 0 else f"after {h[0].get('train_episode')} episodes"
                               for h in histories if len(h) > 1)
            for values, (mean_list, low_list, high_list) in ((firsts, (b, blo, bhi)), (lasts, (a, alo, ahi))):
                mean, low, high = bootstrap_ci([math.nan if v is None else v for v in values]) if values else (math.nan,) * 3
                mean_list.append(mean)
                low_list.append(low)
                high_list.append(high)
    if not categories:
        return
    before_text = ("before: the untrained policy (train_episode 0)" if before_kind == {"untrained"} else
                   "before: the first greedy evaluation (" + ", ".join(sorted(before_kind)) + ")")
    fig, axes = plt.subplots(2, 1, figsize=(max(7, 1.1 * len(categories) + 2), 8), squeeze=False)
    titles = {"avg_power_w": "over the mission window (energy / (T slot_s))",
              "avg_power_active_w": "while active (energy / (active slots x slot_s))"}
    for ax, (metric, (b, blo, bhi, a, alo, ahi)) in zip(axes[:, 0], rows.items()):
        grouped_bars(ax, categories, ["before training", "after training (final evaluation)"], [b, a], [blo, alo], [bhi, ahi])
        ax.set_ylabel("average power per UAV, W")
        ax.set_title(titles[metric], fontsize=9)
        ax.grid(alpha=0.3, axis="y")
        ax.tick_params(axis="x", labelsize=7)
    axes[0][0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.suptitle("Average power before and after training (Fig. 12)\n" + before_text +
                 "; a method evaluated once (a baseline) has no bar before;\nerror bars: 95% bootstrap CI over training seeds (none with one seed)",
                 fontsize=9)
    fig.tight_layout()
    save(fig, os.path.join(out, "fig12_power_before_after.png"), written)


SIDE_NAMES = ["east", "north", "west", "south"]
MOVE_COLOURS = {"hover": "#d9d9d9", "+x": "#1f77b4", "-x": "#aec7e8", "+y": "#ff7f0e", "-y": "#ffbb78",
                "+z": "#9467bd", "-z": "#c5b0d5"}
ASSOCIATE_COLOUR, FAILED_COLOUR, DROPPED_COLOUR = "#2ca02c", "#d62728", "#8c564b"


def draw_box(ax, size, floors):
    xb, yb, zb = size
    corners = [(0, 0), (xb, 0), (xb, yb), (0, yb), (0, 0)]
    for z in (0, zb):
        ax.plot([c[0] for c in corners], [c[1] for c in corners], [z] * 5, color="black", linewidth=1)
    for x, y in corners[:4]:
        ax.plot([x, x], [y, y], [0, zb], color="black", linewidth=1)
    for k in range(1, floors):  # floor slabs, faint
        z = k * zb / floors
        ax.plot([c[0] for c in corners], [c[1] for c in corners], [z] * 5, color="grey", linewidth=0.4, alpha=0.5)


def plot_trajectories(trace, config, title, path, written):
    """Fig. 13: the UAVs' paths around the building, the users and who served them."""
    records = trace.get("records", [])
    if len(records) < 1 or "positions" not in records[0]:
        return
    building = config.get("scenario", {}).get("building", {})
    size = building.get("size_m", [40.0, 40.0, 50.0])
    floors = int(building.get("floors", 10))
    positions = np.array([r["positions"] for r in records], dtype=float)  # slot, uav, xyz
    served_by = {}
    for r in records[1:]:
        for request in r.get("requests", []):
            if request.get("success"):
                served_by[request["user"]] = request["uav"]
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    draw_box(ax, size, floors)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    users = np.array(records[0].get("users", []), dtype=float).reshape(-1, 3)
    if users.size:
        unserved = [i for i in range(len(users)) if i not in served_by]
        ax.scatter(users[unserved, 0], users[unserved, 1], users[unserved, 2], color="grey", s=10, label="user, not served")
        for m in range(positions.shape[1]):
            mine = [i for i, uav in served_by.items() if uav == m]
            if mine:
                ax.scatter(users[mine, 0], users[mine, 1], users[mine, 2], color=colours[m % len(colours)], s=14,
                           marker="o", edgecolors="black", linewidths=0.3)
    for m in range(positions.shape[1]):
        colour = colours[m % len(colours)]
        path_m = positions[:, m, :]
        name = SIDE_NAMES[m] if m < len(SIDE_NAMES) else str(m)
        ax.plot(path_m[:, 0], path_m[:, 1], path_m[:, 2], color=colour, linewidth=1.6, label=f"UAV {m} ({name})")
        ax.scatter(*path_m[0], color=colour, marker="o", s=40, edgecolors="black")
        ax.scatter(*path_m[-1], color=colour, marker="^", s=60, edgecolors="black")
    margin = 22
    ax.set_xlim(-margin, size[0] + margin)
    ax.set_ylim(-margin, size[1] + margin)
    ax.set_zlim(0, size[2])
    ax.set_box_aspect((size[0] + 2 * margin, size[1] + 2 * margin, size[2]))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=22, azim=-60)
    served = sum(len(r.get("served", [])) for r in records[1:])
    ax.set_title(f"{title}\nUAV paths, first episode of the final evaluation (seed {trace.get('seed')}): "
                 f"{served} of {len(users)} users served in {len(records) - 1} slots\n"
                 "circle: start, triangle: end; users coloured by the UAV that served them", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    save(fig, path, written)


def plot_action_timeline(trace, title, path, written):
    """Fig. 14: per slot and UAV, the decoded action; below, the users served per slot."""
    records = trace.get("records", [])[1:]
    if not records or "decoded" not in records[0]:
        return
    agents = len(records[0]["decoded"])
    slots = len(records)
    height_in = 1.0 + 0.7 * agents + 2.6
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(max(8, 0.22 * slots + 3), height_in),
                                      gridspec_kw={"height_ratios": [agents, 2.2]}, sharex=True)
    font = 8 if slots <= 20 else 6 if slots <= 40 else 4.5
    for t, record in enumerate(records):
        # A request missing from "requests" was dropped before the slot was resolved: another
        # UAV with a higher SNR asked for the same user, or (flat space) it was no candidate.
        outcome = {r["uav"]: r.get("success") for r in record.get("requests", [])}
        for m, decoded in enumerate(record["decoded"]):
            if decoded.get("mode") == "associate":
                colour = (DROPPED_COLOUR if m not in outcome else ASSOCIATE_COLOUR if outcome[m] else FAILED_COLOUR)
                top.add_patch(plt.Rectangle((t + 0.5, m - 0.4), 1, 0.8, color=colour))
                top.text(t + 1, m, str(decoded.get("user")), ha="center", va="center", fontsize=font, color="white")
            else:
                move = decoded.get("move", "hover")
                top.add_patch(plt.Rectangle((t + 0.5, m - 0.4), 1, 0.8, color=MOVE_COLOURS.get(move, "white")))
    top.set_ylim(-0.6, agents - 0.4)
    top.set_yticks(range(agents), [f"UAV {m} ({SIDE_NAMES[m]})" if m < 4 else f"UAV {m}" for m in range(agents)])
    top.invert_yaxis()
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in MOVE_COLOURS.values()]
    names = [f"move {k}" if k != "hover" else "hover" for k in MOVE_COLOURS]
    handles += [plt.Rectangle((0, 0), 1, 1, color=c) for c in (ASSOCIATE_COLOUR, FAILED_COLOUR, DROPPED_COLOUR)]
    names += ["associate: served (number: the user)", "associate: failed (the slot's SINR check)",
              "associate: dropped (another UAV took the user)"]
    # Below both panels, so that the panels share their slot axis without a gap between them.
    legend_in = 0.6  # three rows of 7-point text
    fig.legend(handles, names, fontsize=7, ncol=3, loc="lower center")
    top.set_title(f"{title}\nactions per slot, first episode of the final evaluation (seed {trace.get('seed')}) (Fig. 14)",
                  fontsize=9)
    served = np.array([len(r.get("served", [])) for r in records])
    x = np.arange(1, slots + 1)
    bottom.bar(x, served, color="#2ca02c", width=0.8, label="served in the slot")
    bottom.set_ylabel("users served")
    bottom.set_ylim(0, max(1, served.max()) * 1.45)  # room for the legend
    bottom.set_xlabel("slot")
    bottom.grid(alpha=0.3, axis="y")
    twin = bottom.twinx()
    twin.plot(x, np.cumsum(served), color="black", linewidth=1.4, label="cumulative")
    twin.set_ylabel("cumulative")
    twin.set_ylim(0, max(1, int(np.cumsum(served)[-1])) * 1.45)
    lines = bottom.get_legend_handles_labels()
    more = twin.get_legend_handles_labels()
    bottom.legend(lines[0] + more[0], lines[1] + more[1], fontsize=7, loc="upper left")
    bottom.set_xlim(0.5, slots + 0.5)
    fig.tight_layout(rect=(0, legend_in / height_in, 1, 1))
    save(fig, path, written)


def read_aggregate_files(folder):
    """The CSV files of `marl report --aggregate --out folder`, each a list of row dicts."""
    names = ["aggregates", "probability_of_improvement", "performance_profile", "sample_efficiency"]
    missing = [n for n in names if not os.path.exists(os.path.join(folder, n + ".csv"))]
    if missing:
        sys.exit(f"plot.py: --aggregates {folder}: no {missing[0]}.csv there (write them with "
                 f"`marl report SWEEP --aggregate --out {folder}`)")
    return {n: read_csv(os.path.join(folder, n + ".csv")) for n in names}


def plot_aggregates(folder, out, proposed, written):
    files = read_aggregate_files(folder)
    scores = list(dict.fromkeys(row["score"] for row in files["aggregates"]))
    for score in scores:
        rows = [r for r in files["aggregates"] if r["score"] == score]
        methods = list(dict.fromkeys(r["method"] for r in rows))
        statistics = list(dict.fromkeys(r["statistic"] for r in rows))
        estimate = {(r["method"], r["statistic"]): (float(r["estimate"]), float(r["low"]), float(r["high"])) for r in rows}
        iqm = {m: estimate[(m, "IQM")][0] for m in methods if (m, "IQM") in estimate}
        # Methods from the lowest IQM (bottom) to the highest (top), in every figure.
        methods.sort(key=lambda m: iqm.get(m, -math.inf))
        colours = {m: plt.cm.tab10(i % 10) for i, m in enumerate(reversed(methods))}
        name = safe_name(score)

        fig, axes = plt.subplots(1, len(statistics), figsize=(3.2 * len(statistics), 0.45 * len(methods) + 1.4),
                                 sharey=True, squeeze=False)
        for ax, statistic in zip(axes[0], statistics):
            for y, method in enumerate(methods):
                point, low, high = estimate[(method, statistic)]
                ax.barh(y, high - low, left=low, height=0.6, color=colours[method], alpha=0.75)
                ax.vlines(point, y - 0.3, y + 0.3, color="black", linewidth=1.5)
            ax.set_title(statistic)
            ax.grid(axis="x", alpha=0.3)
            ax.set_yticks(range(len(methods)), methods)
        fig.supxlabel(f"normalised score: {score}")
        fig.tight_layout()
        save(fig, os.path.join(out, f"aggregate_intervals_{name}.png"), written)

        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for method in reversed(methods):
            points = [r for r in files["performance_profile"] if r["score"] == score and r["method"] == method]
            tau = [float(r["tau"]) for r in points]
            ax.plot(tau, [float(r["fraction"]) for r in points], color=colours[method], label=method, linewidth=1.6)
            ax.fill_between(tau, [float(r["low"]) for r in points], [float(r["high"]) for r in points],
                            color=colours[method], alpha=0.2, linewidth=0)
        ax.set_xlabel(f"normalised score ({score}) tau")
        ax.set_ylabel("fraction of runs x tasks with score > tau")
        ax.set_title("Performance profile")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        save(fig, os.path.join(out, f"performance_profile_{name}.png"), written)

        pairs = {(r["method_x"], r["method_y"]): (float(r["probability"]), float(r["low"]), float(r["high"]))
                 for r in files["probability_of_improvement"] if r["score"] == score}
        chosen = proposed or max(iqm, key=iqm.get)
        if chosen not in methods:
            sys.exit(f"plot.py: --proposed {chosen}: no such method for {score} (methods: {', '.join(methods)})")
        order = list(reversed(methods))
        fig, (heat, bars) = plt.subplots(1, 2, figsize=(6 + 0.55 * len(methods), 0.5 * len(methods) + 2),
                                         gridspec_kw={"width_ratios": [len(methods), 4]})
        matrix = np.full((len(order), len(order)), np.nan)
        for i, x in enumerate(order):
            for j, y in enumerate(order):
                if (x, y) in pairs:
                    matrix[i, j] = pairs[(x, y)][0]
        heat.imshow(matrix, cmap="RdBu", vmin=0.0, vmax=1.0)
        for i in range(len(order)):
            for j in range(len(order)):
                if not np.isnan(matrix[i, j]):
                    heat.text(j, i, f"{matrix[i, j]:.2f}", ha="center", va="center", fontsize=6)
        heat.set_xticks(range(len(order)), order, rotation=60, ha="right", fontsize=7)
        heat.set_yticks(range(len(order)), order, fontsize=7)
        heat.set_title("P(row > column)")
        others = [m for m in methods if m != chosen]
        for y, other in enumerate(others):
            point, low, high = pairs[(chosen, other)]
            bars.barh(y, high - low, left=low, height=0.6, color=colours[other], alpha=0.75)
            bars.vlines(point, y - 0.3, y + 0.3, color="black", linewidth=1.5)
        bars.axvline(0.5, color="grey", linestyle="--", linewidth=1)
        bars.set_yticks(range(len(others)), others, fontsize=7)
        bars.set_xlim(0, 1)
        bars.set_title(f"P({chosen} > method)", fontsize=9)
        fig.tight_layout()
        save(fig, os.path.join(out, f"probability_of_improvement_{name}.png"), written)

        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for method in reversed(methods):
            points = sorted((int(r["train_episode"]), float(r["iqm"]), float(r["low"]), float(r["high"]))
                            for r in files["sample_efficiency"] if r["score"] == score and r["method"] == method)
            if not points:
                continue
            if len(points) == 1:
                ax.axhline(points[0][1], linestyle="--", linewidth=1.2, color=colours[method], label=method)
                continue
            x = [p[0] for p in points]
            ax.plot(x, [p[1] for p in points], color=colours[method], label=method, linewidth=1.6)
            ax.fill_between(x, [p[2] for p in points], [p[3] for p in points], color=colours[method], alpha=0.2,
                            linewidth=0)
        ax.set_xlabel("training episode")
        ax.set_ylabel(f"IQM of the normalised score ({score})")
        ax.set_title("Sample efficiency")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        save(fig, os.path.join(out, f"sample_efficiency_{name}.png"), written)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("paths", nargs="*")
    parser.add_argument("--aggregates", metavar="DIR", default=None,
                        help="draw the aggregate figures from the files of `marl report SWEEP --aggregate --out DIR`")
    parser.add_argument("--proposed", metavar="METHOD", default=None,
                        help="with --aggregates: the method whose P(METHOD > other) is drawn with intervals")
    parser.add_argument("--out", default=None)
    parser.add_argument("--smooth", type=int, default=0, help="moving-average window (default: episodes / 50)")
    parser.add_argument("--where", action="append", default=[], metavar="KEY=VALUE",
                        help="only runs whose resolved config has this value, e.g. "
                             "scenario.channel.sinr_threshold_db=-4.4 (repeatable)")
    parser.add_argument("--average-over", action="append", default=[], metavar="KEY",
                        help="average each curve over the runs that differ in KEY too, e.g. "
                             "scenario.users.count (repeatable)")
    args = parser.parse_args()
    if args.aggregates:
        if args.paths:
            sys.exit("plot.py: --aggregates DIR draws the aggregate figures alone: give no run folders with it")
        out = args.out or args.aggregates
        os.makedirs(out, exist_ok=True)
        written = []
        plot_aggregates(args.aggregates, out, args.proposed, written)
        for path in written:
            print(f"wrote {path}")
        return
    if not args.paths:
        parser.error("give run folders (or a sweep folder), or --aggregates DIR")
    unknown = [key for key in args.average_over if "." not in key]
    if unknown:
        sys.exit(f"plot.py: --average-over takes a dotted config key such as scenario.users.count, got {unknown[0]}")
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
            groups.setdefault(group_key(config, args.average_over), []).append((run, config))
    if not groups:
        sys.exit("plot.py: no run matches " + " ".join(args.where))
    for key in args.average_over:
        if not any(key in flatten(config) for members in groups.values() for _, config in members):
            sys.exit(f"plot.py: --average-over {key}: no run's config.toml has this key")

    group_label = make_labeller(groups, args.average_over)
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
    curve_labels = sorted(ax.get_legend_handles_labels()[1])
    written.append(f"{path} ({len(curve_labels)} curve{'s' if len(curve_labels) != 1 else ''}: {'; '.join(curve_labels)})")

    # Greedy evaluation metrics over training.
    metrics = ["return", "connection_ratio", "steps_to_full", "full_association", "avg_power_w", "optimal_rate",
               "balanced_steps"]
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
    # The seed paper's evaluation figures, for uavbs runs (one panel per condition: not for
    # curves averaged over conditions).
    uavbs = {key: (uavbs_panel(members[0][1]), members) for key, members in groups.items()
             if members[0][1].get("scenario", {}).get("name") == "uavbs" and not args.average_over}
    if uavbs:
        label = method_labeller({key: members for key, (_, members) in uavbs.items()})
        plot_cumulative_association(uavbs, label, out, written)
        plot_steps_to_full(uavbs, label, out, written)
        plot_power_before_after(uavbs, label, out, written)
        for key, (panel, members) in sorted(uavbs.items(), key=lambda item: label(item[0])):
            run, config = sorted(members)[0]
            trace = read_json(os.path.join(run, "eval_trace.json"))
            if not trace:
                continue
            name = label(key) + (f" N={panel[0]} {panel[1]:g}dB" if panel[0] else "")
            title = f"{name} (run {os.path.basename(run)}, seed {config.get('run', {}).get('seed')})"
            plot_trajectories(trace, config, title, os.path.join(out, f"fig13_trajectories_{safe_name(name)}.png"), written)
            plot_action_timeline(trace, title, os.path.join(out, f"fig14_action_timeline_{safe_name(name)}.png"), written)
    for path in written:
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
