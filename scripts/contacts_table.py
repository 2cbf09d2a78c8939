#!/usr/bin/env python3
"""Foot planting's effect, per pair: the same method's results with
`--contacts on` (ON) and off (OFF), from scripts/score.sh's scores.jsonl, and
copy's penetration (COPY, off) beside it.

  scripts/contacts_table.py --label LABEL --off NAME --on NAME --copy NAME [...]

Each NAME is a build/results/NAME folder (several --label/--off/--on/--copy
groups may be given, in order). Prints one markdown row per pair: skate, slide,
local and global MSE as on / off ratios, penetration on / off / copy's, and
whether the issue's targets hold (skate <= 0.6x, local and global <= 1.02x,
penetration <= copy's).
"""
import argparse
import json
import os
import sys


def load(name):
    path = os.path.join("build", "results", name, "scores.jsonl")
    with open(path) as f:
        return {row["pair"]: row["scores"] for row in map(json.loads, f)}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--label", action="append", required=True)
    parser.add_argument("--off", action="append", required=True)
    parser.add_argument("--on", action="append", required=True)
    parser.add_argument("--copy", action="append", required=True)
    parser.add_argument("--chart", help="also write a `retarget chart` spec here: per pair, "
                        "skate and local MSE on/off of each --chart-label group")
    parser.add_argument("--chart-label", action="append", default=[])
    args = parser.parse_args()
    chart_rows = {}  # pair -> {label: (skate, local)}
    if not (len(args.label) == len(args.off) == len(args.on) == len(args.copy)):
        sys.exit("contacts_table: give --label, --off, --on and --copy the same number of times")
    print("| method | pair | skate on/off | slide on/off | local on/off | global on/off "
          "| penetration on / off / copy | targets |")
    print("|---|---|---|---|---|---|---|---|")
    groups = {}  # label -> lists of ratios, for the mean rows
    for label, off_name, on_name, copy_name in zip(args.label, args.off, args.on, args.copy):
        off, on, copy = load(off_name), load(on_name), load(copy_name)
        group = groups.setdefault(label, {"skate": [], "slide": [], "local_mse": [],
                                          "global_mse": [], "met": 0, "pairs": 0})
        for pair, s_off in off.items():
            if pair not in on:
                continue
            s_on = on[pair]
            r = {k: s_on[k][0] / s_off[k][0] if s_off[k][0] else float("nan")
                 for k in ("skate", "slide", "local_mse", "global_mse")}
            pen_copy = copy.get(pair, {}).get("penetration", [float("nan")])[0]
            ok = (r["skate"] <= 0.6 and r["local_mse"] <= 1.02 and r["global_mse"] <= 1.02 and
                  s_on["penetration"][0] <= pen_copy + 1e-12)
            for k in ("skate", "slide", "local_mse", "global_mse"):
                group[k].append(r[k])
            if label in args.chart_label:
                chart_rows.setdefault(pair, {})[label] = (r["skate"], r["local_mse"])
            group["met"] += ok
            group["pairs"] += 1
            print(f"| {label} | {pair} | {r['skate']:.2f} | {r['slide']:.2f} | "
                  f"{r['local_mse']:.3f} | {r['global_mse']:.3f} | {s_on['penetration'][0]:.3f} / "
                  f"{s_off['penetration'][0]:.3f} / {pen_copy:.3f} | {'yes' if ok else 'no'} |")
    if args.chart:
        series = [f"{label}: {what} on/off" for label in args.chart_label
                  for what in ("skate", "local MSE")]
        chart_groups = [{"label": pair, "values": [v for label in args.chart_label
                                             for v in values[label]]}
                        for pair, values in chart_rows.items()
                        if all(label in values for label in args.chart_label)]
        with open(args.chart, "w") as f:
            json.dump({"title": "Foot planting: with / without, per pair (1 = no change)",
                       "series": series, "groups": chart_groups, "reference": 1.0}, f)
    print()
    print("| method | pairs | mean skate on/off | mean slide | mean local | mean global | pairs meeting every target |")
    print("|---|---|---|---|---|---|---|")
    for label, g in groups.items():
        if not g["pairs"]:
            continue
        mean = {k: sum(g[k]) / len(g[k]) for k in ("skate", "slide", "local_mse", "global_mse")}
        print(f"| {label} | {g['pairs']} | {mean['skate']:.2f} | {mean['slide']:.2f} | "
              f"{mean['local_mse']:.3f} | {mean['global_mse']:.3f} | {g['met']} |")


if __name__ == "__main__":
    main()
