#!/usr/bin/env python3
"""Tables of docs/RESULTS.md from scripts/score.sh's scores.jsonl files.

  results_table.py --copy COPY.jsonl --known A:B ... --new A:B ... --run NAME=FILE.jsonl ...
                   [--chart SPEC.json --chart-run NAME]

Per split (known characters / held-out character) the mean over pairs of each
pair's mean, +- the combined standard error (sqrt(sum SE^2) / pairs); then the
accuracy target on the held-out pairs: the mean over pairs of model / copy.
--chart writes a `retarget chart` spec: per pair (known, then held-out), the
--chart-run run's local and global MSE over copy's.
Runs that differ only by a -seedN part of their name (no part: seed 1) are also
summarised over seeds: the mean of the runs' split means +- the standard error
over seeds (sample std / sqrt(seeds)), which is what tells a setting from noise.
"""
import argparse
import json
import math
import re
from collections import OrderedDict


def load(path):
    with open(path) as f:
        return {row["pair"]: row["scores"] for row in map(json.loads, f) if row}


def label(pair):
    return pair.replace(":", " -> ")


def split_mean(scores, pairs, key):
    values = [scores[label(p)][key] for p in pairs if label(p) in scores]
    if len(values) != len(pairs):
        return None
    mean = sum(v[0] for v in values) / len(values)
    se = math.sqrt(sum(v[1] ** 2 for v in values)) / len(values)
    return mean, se


def over_seeds(methods, known, new):
    """Rows of the over-seeds table: (base run, seeds, 4 x (mean, SE over seeds))."""
    groups = OrderedDict()
    for name, s in methods[1:]:
        groups.setdefault(re.sub(r"-seed\d+", "", name), []).append(s)
    rows = []
    for base, runs in groups.items():
        if len(runs) < 2:
            continue
        cells = []
        for pairs, key in ((known, "local_mse"), (known, "global_mse"), (new, "local_mse"),
                           (new, "global_mse")):
            means = [m[0] for m in (split_mean(r, pairs, key) for r in runs) if m is not None]
            if len(means) != len(runs):
                cells.append(None)
                continue
            mean = sum(means) / len(means)
            sd = math.sqrt(sum((v - mean) ** 2 for v in means) / (len(means) - 1))
            cells.append((mean, sd / math.sqrt(len(means))))
        rows.append((base, len(runs), cells))
    return rows


def fmt(v):
    return "n/a" if v is None else "%.2f +- %.2f" % v


def write_chart(path, run, scores, copy, pairs):
    groups = []
    for p in pairs:
        if label(p) in scores and label(p) in copy:
            groups.append({"label": label(p), "values": [
                scores[label(p)][k][0] / copy[label(p)][k][0] for k in ("local_mse", "global_mse")]})
    with open(path, "w") as f:
        json.dump({"title": "%s: MSE over copy's per pair (1 = copy)" % run,
                   "series": ["local MSE / copy", "global MSE / copy"], "groups": groups,
                   "reference": 1.0}, f, indent=1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--copy", required=True)
    ap.add_argument("--known", nargs="+", required=True)
    ap.add_argument("--new", nargs="+", required=True)
    ap.add_argument("--run", action="append", default=[])
    ap.add_argument("--chart")
    ap.add_argument("--chart-run")
    args = ap.parse_args()
    methods = [("copy", load(args.copy))]
    for r in args.run:
        name, path = r.split("=", 1)
        methods.append((name, load(path)))
    copy = methods[0][1]
    if args.chart:
        write_chart(args.chart, args.chart_run, dict(methods)[args.chart_run], copy,
                    args.known + args.new)

    print("| method | known: local MSE | known: global MSE | new character: local MSE "
          "| new character: global MSE | new: foot skate |")
    print("|---|---|---|---|---|---|")
    for name, s in methods:
        print("| %s | %s | %s | %s | %s | %s |" % (
            name, fmt(split_mean(s, args.known, "local_mse")),
            fmt(split_mean(s, args.known, "global_mse")),
            fmt(split_mean(s, args.new, "local_mse")), fmt(split_mean(s, args.new, "global_mse")),
            fmt(split_mean(s, args.new, "skate"))))
    seeds = over_seeds(methods, args.known, args.new)
    if seeds:
        print()
        print("Over seeds (mean of the runs' split means +- SE over seeds):")
        print()
        print("| run | seeds | known: local MSE | known: global MSE | new character: local MSE "
              "| new character: global MSE |")
        print("|---|---|---|---|---|---|")
        for base, count, cells in seeds:
            print("| %s | %d | %s |" % (base, count, " | ".join(fmt(c) for c in cells)))
    print()
    print("Accuracy target on the held-out character (mean over %d pairs of model / copy; "
          "target: global <= 0.5, local <= 1, skate <= 1):" % len(args.new))
    print()
    print("| method | global / copy | local / copy | foot skate / copy | met |")
    print("|---|---|---|---|---|")
    for name, s in methods[1:]:
        ratios = {}
        for key in ("global_mse", "local_mse", "skate"):
            r = [s[label(p)][key][0] / copy[label(p)][key][0] for p in args.new
                 if label(p) in s and label(p) in copy and copy[label(p)][key][0] > 0]
            ratios[key] = sum(r) / len(r) if len(r) == len(args.new) else float("nan")
        met = ratios["global_mse"] <= 0.5 and ratios["local_mse"] <= 1 and ratios["skate"] <= 1
        print("| %s | %.3f | %.3f | %.3f | %s |" % (name, ratios["global_mse"], ratios["local_mse"],
                                                   ratios["skate"], "yes" if met else "no"))
    print()
    print("peer-san (Aj -> BigVegas, %s): local / global MSE" % "87 clips")
    print()
    print("| method | local MSE | global MSE | normalised | foot skate |")
    print("|---|---|---|---|---|")
    for name, s in methods:
        p = s.get("peer-san Aj -> BigVegas")
        if p:
            print("| %s | %s | %s | %s | %s |" % (name, fmt(tuple(p["local_mse"])),
                                                  fmt(tuple(p["global_mse"])), fmt(tuple(p["norm"])),
                                                  fmt(tuple(p["skate"]))))


if __name__ == "__main__":
    main()
