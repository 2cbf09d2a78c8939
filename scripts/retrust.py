#!/usr/bin/env python3
"""Copies a trained model version with another serving rule in its manifest (the weights
are the same files; only network_config changes), for re-scoring a trained model served
another way: the trust region's rule, no trust region, or the root scale left out.

  retrust.py SRC_VERSION_DIR DST_MODELS_DIR NAME [--inside X --beyond Y] [--no-trust]
             [--serve-root-scale true|false]

DST_MODELS_DIR/NAME/1/ gets SRC's weights and its manifest with the change.
"""
import argparse
import json
import os
import shutil


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("src")
    ap.add_argument("dst_models")
    ap.add_argument("name")
    ap.add_argument("--inside", type=float)
    ap.add_argument("--beyond", type=float)
    ap.add_argument("--no-trust", action="store_true")
    ap.add_argument("--serve-root-scale", choices=["true", "false"])
    args = ap.parse_args()
    with open(os.path.join(args.src, "manifest.json")) as f:
        manifest = json.load(f)
    config = manifest["network_config"]
    if args.no_trust:
        config.pop("trust_region", None)
    elif args.inside is not None or args.beyond is not None:
        if "trust_region" not in config:
            raise SystemExit("retrust: %s has no trust region (no span) to change" % args.src)
        if args.inside is not None:
            config["trust_region"]["inside"] = args.inside
        if args.beyond is not None:
            config["trust_region"]["beyond"] = args.beyond
    if args.serve_root_scale == "false":
        config["serve_root_scale"] = False
    elif args.serve_root_scale == "true":
        config.pop("serve_root_scale", None)
    manifest["model_name"] = args.name
    manifest["version"] = 1
    out = os.path.join(args.dst_models, args.name, "1")
    if os.path.exists(out):
        shutil.rmtree(out)
    os.makedirs(out)
    for entry in os.listdir(args.src):
        if entry != "manifest.json":
            shutil.copy2(os.path.join(args.src, entry), out)
    with open(os.path.join(out, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=2, sort_keys=True)
        f.write("\n")
    print(out)


if __name__ == "__main__":
    main()
