#!/usr/bin/env python3
"""Retargets a whole clip in one call and prints the first answers.

  PYTHONPATH=build/python python3 client/python/examples/send_clip.py \
      --server localhost:50051 [--model default] [--token-file F] [--tls-ca ca.pem]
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
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--contacts", action="store_true", help="plant the feet")
    parser.add_argument("--token-file")
    parser.add_argument("--tls-ca")
    args = parser.parse_args()
    token = open(args.token_file).read().strip() if args.token_file else None
    with retarget_client.connect(args.server, token=token, tls_ca=args.tls_ca) as client:
        print("models:", [m["name"] for m in retarget_client.list_models(client)])
        result = retarget_client.retarget_clip(client, args.model, humanoid_rig.SOURCE,
                                               humanoid_rig.TARGET,
                                               humanoid_rig.walk_frames(args.frames),
                                               contacts=args.contacts)
        print("model %s version %d on %s: %d frames on joints %s" % (
            result["model"], result["version"], result["device"], len(result["frames"]),
            result["target_joints"]))
        for answer in result["frames"][:3]:
            print(answer["index"], answer["root_translation"], answer["rotations"][1])


if __name__ == "__main__":
    main()
