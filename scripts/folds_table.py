#!/usr/bin/env python3
"""The leave-one-out table of docs/RESULTS.md from scripts/score.sh's scores.jsonl files.

  folds_table.py --name NAME --characters C... [--fold C=NAME2 ...] [--xy] [--chart SPEC.json]

Fold C = the model trained with C held out: results build/results/exp-NAME-noC (no suffix
for BigVegas, the first held-out character of earlier runs), copy in exp-copy-noC. Per fold,
the mean over the pairs onto C of model / copy for local MSE, global MSE and foot skate;
targets: each <= 1 on every fold and the mean global over folds <= 0.8. With --xy, the
rows of exp-NAME-xy (X Bot <-> Y Bot) beside exp-copy-xy. --fold C=NAME2 takes fold C from
the results of NAME2 instead (named in the table). --chart writes a `retarget chart` spec:
per fold, the three ratios as bars (1 = copy).
"""
import argparse
import json
import os

KEYS = (("local_mse", "local"), ("global_mse", "global"), ("skate", "skate"))


def load(path):
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return {row["pair"]: row["scores"] for row in map(json.loads, f) if row}


def suffix(character):
    return "" if character == "BigVegas" else "-no" + character


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--name", required=True)
    ap.add_argument("--characters", nargs="+", required=True)
    ap.add_argument("--xy", action="store_true")
    ap.add_argument("--fold", action="append", default=[])
    ap.add_argument("--chart")
    args = ap.parse_args()
    names = dict(f.split("=", 1) for f in args.fold)
    print(f"## {args.name}: each character held out in turn (model / copy on the pairs onto it)")
    print()
    print("| held out | pairs | local / copy | global / copy | skate / copy | model global | copy global | every ratio <= 1 |")
    print("|---|---|---|---|---|---|---|---|")
    folds = []
    for c in args.characters:
        name = names.get(c, args.name)
        model = load(f"build/results/exp-{name}{suffix(c)}/scores.jsonl")
        copy = load(f"build/results/exp-copy{suffix(c)}/scores.jsonl")
        if model is None or copy is None:
            print(f"| {c} | not scored | | | | | | |")
            continue
        pairs = [p for p in model if p.endswith(" -> " + c) and p in copy]
        if not pairs:
            print(f"| {c} | no pair onto {c} | | | | | | |")
            continue
        ratios = {k: sum(model[p][k][0] / copy[p][k][0] for p in pairs) / len(pairs) for k, _ in KEYS}
        mg = sum(model[p]["global_mse"][0] for p in pairs) / len(pairs)
        cg = sum(copy[p]["global_mse"][0] for p in pairs) / len(pairs)
        # A fold the trust region leaves to copy scores copy to float32 rounding
        # (the model's path runs its FK in float32): within 0.05 % counts as equal.
        ok = all(ratios[k] <= 1.0005 for k, _ in KEYS)
        label = c if name == args.name else f"{c} ({name})"
        folds.append((label, ratios, ok))
        print(f"| {label} | {len(pairs)} | {ratios['local_mse']:.3f} | {ratios['global_mse']:.3f} | "
              f"{ratios['skate']:.3f} | {mg:.2f} | {cg:.2f} | {'yes' if ok else 'no'} |")
    if folds:
        mean = {k: sum(r[k] for _, r, _ in folds) / len(folds) for k, _ in KEYS}
        met = (len(folds) == len(args.characters) and all(ok for _, _, ok in folds) and
               mean["global_mse"] <= 0.8)
        print(f"| mean of {len(folds)} folds | | {mean['local_mse']:.3f} | {mean['global_mse']:.3f} | "
              f"{mean['skate']:.3f} | | | |")
        print()
        print(f"Targets (every fold local, global, skate <= 1.0x copy; mean global <= 0.8x): "
              f"{'met' if met else 'NOT met'}.")
        if args.chart:
            groups = [{"label": label, "values": [r[k] for k, _ in KEYS]} for label, r, _ in folds]
            groups.append({"label": "mean", "values": [mean[k] for k, _ in KEYS]})
            with open(args.chart, "w") as f:
                json.dump({"title": f"{args.name}: each character held out, model / copy on the pairs onto it",
                           "series": [f"{what} / copy" for _, what in KEYS], "groups": groups,
                           "reference": 1.0}, f, indent=1)
    if args.xy:
        model = load(f"build/results/exp-{args.name}-xy/scores.jsonl")
        copy = load("build/results/exp-copy-xy/scores.jsonl")
        print()
        print("X Bot <-> Y Bot (bodies outside the six; MSEs in m2):")
        print()
        print("| clip | copy global | model global | global / copy | local / copy | skate / copy |")
        print("|---|---|---|---|---|---|")
        for p in (model or {}):
            if p not in copy:
                continue
            r = {k: model[p][k][0] / copy[p][k][0] if copy[p][k][0] > 0 else float("nan") for k, _ in KEYS}
            print(f"| {p} | {copy[p]['global_mse'][0]:.6f} | {model[p]['global_mse'][0]:.6f} | "
                  f"{r['global_mse']:.3f} | {r['local_mse']:.3f} | {r['skate']:.3f} |")


if __name__ == "__main__":
    main()
