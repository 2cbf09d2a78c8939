#!/usr/bin/env python3
"""Hostile and broken clients against a running retarget-server, for the
memory bounds of README "Before the token" (docs/BENCHMARKS.md "Hostile
clients"). Prints the server's resident memory (VmRSS, VmHWM) before and
after each attack; run on the server's machine.

  python3 scripts/hostile_clients.py --server 127.0.0.1:50051 --pid PID \
      --token TOKEN [--metrics 127.0.0.1:9464]

Needs python3-grpcio and the generated module (PYTHONPATH=build/python).
Loopback only: it sends what an attacker would."""

import argparse
import threading
import time
import urllib.request

import grpc

import retarget_client as rc


def memory_kb(pid):
    values = {}
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith(("VmRSS", "VmHWM")):
                key, value = line.split(":")
                values[key] = int(value.split()[0])
    return values


def report(name, pid, before):
    after = memory_kb(pid)
    print("%-58s VmRSS %7d -> %7d kB, peak %7d -> %7d kB (+%d kB)" % (
        name, before["VmRSS"], after["VmRSS"], before["VmHWM"], after["VmHWM"],
        after["VmHWM"] - before["VmHWM"]))


def unauthenticated_clips(addr, compress):
    """Four concurrent 16 MB RetargetClip requests of empty frames, no token."""
    data = b"\x12\x00" * (8 << 20)  # field 2 (frames): 8 Mi empty Frame messages

    def call():
        channel = grpc.insecure_channel(addr, options=[("grpc.max_send_message_length", 64 << 20)])
        stub = channel.unary_unary("/retarget.v1.Retargeter/RetargetClip",
                                   request_serializer=lambda x: x,
                                   response_deserializer=lambda x: x)
        try:
            stub(data, timeout=60, compression=grpc.Compression.Gzip if compress else None)
        except grpc.RpcError as e:
            print("   ", e.code().name, e.details()[:80])
        channel.close()

    threads = [threading.Thread(target=call) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def humanoid_with_long_names(joints=512, name_bytes=256):
    canon = [("Hips", -1, (0, 100, 0)), ("Spine", 0, (0, 10, 0)), ("Spine1", 1, (0, 10, 0)),
             ("Spine2", 2, (0, 10, 0)), ("Neck", 3, (0, 15, 0)), ("Head", 4, (0, 10, 0)),
             ("LeftShoulder", 3, (5, 10, 0)), ("LeftArm", 6, (10, 0, 0)),
             ("LeftForeArm", 7, (25, 0, 0)), ("LeftHand", 8, (25, 0, 0)),
             ("RightShoulder", 3, (-5, 10, 0)), ("RightArm", 10, (-10, 0, 0)),
             ("RightForeArm", 11, (-25, 0, 0)), ("RightHand", 12, (-25, 0, 0)),
             ("LeftUpLeg", 0, (10, -5, 0)), ("LeftLeg", 14, (0, -45, 0)),
             ("LeftFoot", 15, (0, -42, 0)), ("LeftToeBase", 16, (0, -6, 12)),
             ("RightUpLeg", 0, (-10, -5, 0)), ("RightLeg", 18, (0, -45, 0)),
             ("RightFoot", 19, (0, -42, 0)), ("RightToeBase", 20, (0, -6, 12))]
    out = [{"name": n, "parent": p, "rest_translation": t} for n, p, t in canon]
    for i in range(joints - len(out)):
        name = "x%05d" % i
        out.append({"name": name + "n" * (name_bytes - len(name)), "parent": 5,
                    "rest_translation": (0, 1, 0)})
    return {"joints": out}


def held_streams(addr, token, count=4, seconds=8):
    """`count` streams of the largest skeleton the server takes (512 joints,
    256-byte names), each answered once and then held open."""
    skeleton = humanoid_with_long_names()
    frame = {"root_translation": [0, 100, 0], "rotations": [[1, 0, 0, 0]] * 512}

    def hold():
        client = rc.connect(addr, token=token)

        def frames():
            yield frame
            time.sleep(seconds + 5)

        try:
            for _ in rc.stream(client, "default", skeleton, skeleton, frames(), pace=False):
                pass
        except Exception:  # the stream ends when the script does
            pass

    for _ in range(count):
        threading.Thread(target=hold, daemon=True).start()
    time.sleep(seconds)


def metrics_post(metrics, megabytes=512):
    body = b"\0" * (megabytes << 20)
    request = urllib.request.Request("http://%s/metrics" % metrics, data=body, method="POST")
    try:
        urllib.request.urlopen(request, timeout=60)
        print("    200")
    except urllib.error.HTTPError as e:
        print("   ", e.code)
    except OSError as e:  # the server may close before the body is sent
        print("   ", e)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--server", required=True)
    parser.add_argument("--pid", type=int, required=True)
    parser.add_argument("--token", required=True)
    parser.add_argument("--metrics", default="")
    args = parser.parse_args()
    for compress in (True, False):
        before = memory_kb(args.pid)
        unauthenticated_clips(args.server, compress)
        report("4 unauthenticated 16 MB clips, %s" % ("gzip" if compress else "plain"),
               args.pid, before)
    before = memory_kb(args.pid)
    held_streams(args.server, args.token)
    report("4 held streams, 512 joints with 256-byte names", args.pid, before)
    if args.metrics:
        before = memory_kb(args.pid)
        metrics_post(args.metrics)
        report("a 512 MB POST to /metrics", args.pid, before)


if __name__ == "__main__":
    main()
