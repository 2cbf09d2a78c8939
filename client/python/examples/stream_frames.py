#!/usr/bin/env python3
"""Streams frames paced at --fps like a live capture and prints latencies.

  PYTHONPATH=build/python python3 client/python/examples/stream_frames.py \
      --server localhost:50051 [--model default] --fps 120 [--token-file F] [--tls-ca ca.pem]

In a DCC, replace humanoid_rig.walk_frames() by a generator that reads the
capture device and pass pace=False (the device paces itself).
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import retarget_client  # noqa: E402
import humanoid_rig  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--server", required=True)
    parser.add_argument("--model", default="default",
                        help="a model on the server (default: the project's, models/default)")
    parser.add_argument("--fps", type=float, default=120.0)
    parser.add_argument("--frames", type=int, default=240)
    parser.add_argument("--contacts", action="store_true", help="plant the feet")
    parser.add_argument("--token-file")
    parser.add_argument("--tls-ca")
    args = parser.parse_args()
    token = open(args.token_file).read().strip() if args.token_file else None
    latencies = []
    with retarget_client.connect(args.server, token=token, tls_ca=args.tls_ca) as client:
        for answer in retarget_client.stream(client, args.model, humanoid_rig.SOURCE,
                                             humanoid_rig.TARGET,
                                             humanoid_rig.walk_frames(args.frames, args.fps),
                                             fps=args.fps, contacts=args.contacts):
            if "opened" in answer:
                print("session:", answer["opened"])
                continue
            latencies.append(answer["latency_ms"])
    latencies.sort()
    if latencies:
        def pct(p):  # nearest rank, as retarget-client reports
            import math
            return latencies[max(1, math.ceil(p / 100 * len(latencies))) - 1]
        print("frames %d  p50 %.2f ms  p95 %.2f ms  p99 %.2f ms" % (
            len(latencies), pct(50), pct(95), pct(99)))


if __name__ == "__main__":
    main()
