"""Driven by ServerPythonClientTest (python_client_test.cc): runs the Python
client module (client/python/retarget_client) against a real retarget-server.

  python3 python_client_check.py --server ADDR --input IN.json --output OUT.json

IN.json: {"model", "fps", "source", "target", "frames"} in the module's plain
data conventions. OUT.json: {"models": list_models(), "clip": retarget_clip(),
"stream_opened": the stream's first item, "stream": its answers, and the same
with contacts=True as "planted_clip", "planted_stream_opened", "planted_stream", and
"mapped_clip": the clip of a renamed source with source_joint_map, and
"referenced_clip" / "referenced_stream": with the first frame as the source's
reference pose}.
IN.json also names the source's canonical joints in order ("canonical_names").
"""

import argparse
import json
import sys

import retarget_client


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--server", required=True)
    parser.add_argument("--input", required=True)
    parser.add_argument("--output", required=True)
    args = parser.parse_args()
    with open(args.input) as f:
        job = json.load(f)
    with retarget_client.connect(args.server, timeout=10) as client:
        models = retarget_client.list_models(client)
        clip = retarget_client.retarget_clip(
            client, job["model"], job["source"], job["target"], job["frames"], fps=job["fps"])
        # Sent at once: "answer_all", or a server that falls behind would skip some.
        items = list(retarget_client.stream(client, job["model"], job["source"], job["target"],
                                            job["frames"], fps=job["fps"], pace=False,
                                            queue_policy="answer_all"))
        skipping = list(retarget_client.stream(client, job["model"], job["source"], job["target"],
                                               job["frames"], fps=job["fps"], pace=False,
                                               queue_policy="skip_late"))
        planted = retarget_client.retarget_clip(
            client, job["model"], job["source"], job["target"], job["frames"], fps=job["fps"],
            contacts=True)
        # The source with its joints renamed j0, j1, ... and a map back.
        renamed = {"joints": [dict(j, name="j%d" % i) for i, j in enumerate(job["source"]["joints"])]}
        joint_map = {c: "j%d" % i for i, c in enumerate(job["canonical_names"])}
        mapped = retarget_client.retarget_clip(
            client, job["model"], renamed, job["target"], job["frames"], fps=job["fps"],
            source_joint_map=joint_map)
        # The clip's first frame as the source's reference pose, both ways.
        referenced = retarget_client.retarget_clip(
            client, job["model"], job["source"], job["target"], job["frames"], fps=job["fps"],
            source_reference_frame=0)
        referenced_stream = list(retarget_client.stream(
            client, job["model"], job["source"], job["target"], job["frames"], fps=job["fps"],
            pace=False, queue_policy="answer_all", source_reference_pose=job["frames"][0]))
        planted_stream = list(retarget_client.stream(
            client, job["model"], job["source"], job["target"], job["frames"], fps=job["fps"],
            pace=False, contacts=True, queue_policy="answer_all"))
    with open(args.output, "w") as f:
        json.dump({"models": models, "clip": clip, "stream_opened": items[0].get("opened"),
                   "stream": items[1:], "planted_clip": planted, "mapped_clip": mapped,
                   "planted_stream_opened": planted_stream[0].get("opened"),
                   "planted_stream": planted_stream[1:],
                   "skipping_stream_opened": skipping[0].get("opened"),
                   "skipping_stream": skipping[1:], "referenced_clip": referenced,
                   "referenced_stream_opened": referenced_stream[0].get("opened"),
                   "referenced_stream": referenced_stream[1:]}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
