#!/usr/bin/env python3
"""Where copy's root error on a new body comes from (docs/RESULTS.md, "Why the root
does not generalise"). For each pair SRC:TGT and each validation motion it compares
the ground truth TGT clip with copy's output (scripts/score.sh copy NAME ...) and
prints, per pair, the mean over clips of:

  root error (cm^2, per 120-frame window aligned at its first frame, horizontal / vertical):
    copy          copy's root (source root scaled by the hip-height ratio)
    best k        the source root scaled by the least-squares horizontal and vertical
                  factors of this pair (fitted on these clips: a bound for any
                  constant factor)
    contacts+copy pose    the root moved so that the feet in contact in the source
                  (height < 0.05 h above the clip's floor, speed < 0.005 h per frame,
                  as the foot-skate metric) stay fixed, the feet placed by copy's pose;
                  copy's root velocity elsewhere
    contacts+truth pose   the same with the ground truth's own pose (the truth's root
                  replaced): how much of the truth's root follows from its legs
  bone direction error (degrees, mean over frames) of thigh, shin and foot, copy vs truth

  scripts/root_analysis.py --copy build/results/exp-copy Aj:BigVegas Kaya:BigVegas

Reads build/data/mixamo at run time; writes nothing. Plain Python (no numpy).
"""
import argparse
import math
import os

FEET = ("LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase")
BONES = (("LeftUpLeg", "LeftLeg"), ("LeftLeg", "LeftFoot"), ("LeftFoot", "LeftToeBase"))
WANTED = ("Hips", "Spine", "Head", "LeftUpLeg", "LeftLeg", "RightLeg") + FEET


def rotation(axis, degrees):
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    if axis == "X":
        return ((1, 0, 0), (0, c, -s), (0, s, c))
    if axis == "Y":
        return ((c, 0, s), (0, 1, 0), (-s, 0, c))
    return ((c, -s, 0), (s, c, 0), (0, 0, 1))


def matmul(a, b):
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3))
                 for i in range(3))


def apply(a, v):
    return tuple(sum(a[i][k] * v[k] for k in range(3)) for i in range(3))


def load_positions(path):
    """World positions of WANTED joints per frame, plus rest offsets by joint name."""
    with open(path) as f:
        lines = f.read().split("\n")
    joints = []  # [name, parent, offset, channels, first column]
    stack, last, column, i = [], None, 0, 0
    while not lines[i].strip().startswith("MOTION"):
        t = lines[i].split()
        if t and t[0] in ("ROOT", "JOINT"):
            joints.append([t[1].split(":")[-1], stack[-1] if stack else -1, None, [], 0])
            last = len(joints) - 1
        elif t and t[0] == "End":
            last = None
        elif t and t[0] == "{":
            stack.append(last)
        elif t and t[0] == "}":
            stack.pop()
        elif t and t[0] == "OFFSET" and last is not None and joints[last][2] is None:
            joints[last][2] = tuple(map(float, t[1:4]))
        elif t and t[0] == "CHANNELS" and last is not None:
            joints[last][3], joints[last][4] = t[2:], column
            column += len(t[2:])
        i += 1
    frames = int(lines[i + 1].split()[1])
    names = [j[0] for j in joints]
    needed = set()
    for w in WANTED:
        k = names.index(w)
        while k >= 0:
            needed.add(k)
            k = joints[k][1]
    out = {w: [] for w in WANTED}
    for line in lines[i + 3:i + 3 + frames]:
        values = list(map(float, line.split()))
        world_rotation, world_position = {}, {}
        for k in sorted(needed):
            _, parent, offset, channels, first = joints[k]
            local, position = ((1, 0, 0), (0, 1, 0), (0, 0, 1)), list(offset)
            for c, name in enumerate(channels):
                if name.endswith("position"):
                    if parent < 0:
                        position["XYZ".index(name[0])] = values[first + c]
                else:
                    local = matmul(local, rotation(name[0], values[first + c]))
            if parent < 0:
                world_rotation[k], world_position[k] = local, tuple(position)
            else:
                world_rotation[k] = matmul(world_rotation[parent], local)
                o = apply(world_rotation[parent], offset)
                world_position[k] = tuple(world_position[parent][a] + o[a] for a in range(3))
        for w in WANTED:
            out[w].append(world_position[names.index(w)])
    return out, {j[0]: j[2] for j in joints}


def height(offsets):  # h of method.md's normalised error (8 bones)
    bones = ("Spine", "Spine1", "Spine2", "Neck", "Head", "LeftLeg", "LeftFoot", "LeftToeBase")
    return sum(math.sqrt(sum(x * x for x in offsets[b])) for b in bones if b in offsets)


def contacts(positions, h):
    floor = min(p[1] for j in FEET for p in positions[j])
    result = [[]]
    for t in range(1, len(positions["Hips"])):
        result.append([j for j in FEET if positions[j][t][1] - floor < 0.05 * h and
                       math.dist(positions[j][t], positions[j][t - 1]) < 0.005 * h])
    return result


def root_from_contacts(pose, in_contact):
    """Root path that keeps the contact feet of `pose` fixed (horizontally); elsewhere,
    and vertically, the pose's own root velocity."""
    hips = pose["Hips"]
    root = [list(hips[0])]
    for t in range(1, len(hips)):
        step = [hips[t][a] - hips[t - 1][a] for a in range(3)]
        if in_contact[t]:
            for a in (0, 2):
                step[a] = -sum((pose[j][t][a] - hips[t][a]) - (pose[j][t - 1][a] - hips[t - 1][a])
                               for j in in_contact[t]) / len(in_contact[t])
        root.append([root[-1][a] + step[a] for a in range(3)])
    return root


def windows(n):
    starts = list(range(0, max(1, n - 119), 120))
    return [(s, min(n, s + 120)) for s in starts]


def root_error(pred, truth, k_h=1.0, k_v=1.0):
    n = min(len(pred), len(truth))
    horizontal = vertical = count = 0
    for s, e in windows(n):
        for f in range(s, e):
            d = [(pred[f][a] - pred[s][a]) * (k_v if a == 1 else k_h) - (truth[f][a] - truth[s][a])
                 for a in range(3)]
            horizontal += d[0] ** 2 + d[2] ** 2
            vertical += d[1] ** 2
            count += 1
    return horizontal / count, vertical / count


def best_factors(clips):
    sums = [0.0] * 4  # xx, xy horizontal; xx, xy vertical
    for source, truth in clips:
        n = min(len(source), len(truth))
        for s, e in windows(n):
            for f in range(s, e):
                for a, base in ((0, 0), (2, 0), (1, 2)):
                    x, y = source[f][a] - source[s][a], truth[f][a] - truth[s][a]
                    sums[base] += x * x
                    sums[base + 1] += x * y
    return sums[1] / sums[0], sums[3] / sums[2]


def direction(pose, bone, t):
    v = [pose[bone[1]][t][a] - pose[bone[0]][t][a] for a in range(3)]
    n = math.sqrt(sum(x * x for x in v))
    return [x / n for x in v]


def angle(u, v):
    return math.degrees(math.acos(max(-1.0, min(1.0, sum(a * b for a, b in zip(u, v))))))


def mean(values):
    return sum(values) / len(values)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default="build/data/mixamo")
    ap.add_argument("--copy", required=True, help="scripts/score.sh copy's results folder")
    ap.add_argument("pairs", nargs="+", help="SRC:TGT")
    args = ap.parse_args()
    with open(os.path.join(args.data, "validation_motions.txt")) as f:
        motions = [m.strip()[:-4] if m.strip().endswith(".bvh") else m.strip() for m in f]
    motions = [m for m in motions if m]
    print("| pair | copy | best k (h, v) | contacts + copy pose | contacts + truth pose "
          "| thigh / shin / foot direction, copy vs truth (deg) |")
    print("|---|---|---|---|---|---|")
    for pair in args.pairs:
        src, tgt = pair.split(":")
        rows, clips, angles = [], [], [[], [], []]
        for m in motions:
            source, source_offsets = load_positions(os.path.join(args.data, src, m + ".bvh"))
            truth, _ = load_positions(os.path.join(args.data, tgt, m + ".bvh"))
            copy, _ = load_positions(os.path.join(args.copy, "%s_to_%s" % (src, tgt), m + ".bvh"))
            in_contact = contacts(source, height(source_offsets))
            rows.append((root_error(copy["Hips"], truth["Hips"]),
                         root_error(root_from_contacts(copy, in_contact), truth["Hips"]),
                         root_error(root_from_contacts(truth, in_contact), truth["Hips"])))
            clips.append((source["Hips"], truth["Hips"]))
            for b, bone in enumerate(BONES):
                angles[b] += [angle(direction(copy, bone, t), direction(truth, bone, t))
                              for t in range(min(len(copy["Hips"]), len(truth["Hips"])))]
        k_h, k_v = best_factors(clips)
        best = [root_error(s, t, k_h, k_v) for s, t in clips]
        cell = lambda errors: "%.2f / %.2f" % (mean([e[0] for e in errors]), mean([e[1] for e in errors]))
        print("| %s -> %s | %s | %s (%.3f, %.3f) | %s | %s | %s |" % (
            src, tgt, cell([r[0] for r in rows]), cell(best), k_h, k_v, cell([r[1] for r in rows]),
            cell([r[2] for r in rows]), " / ".join("%.2f" % mean(a) for a in angles)))


if __name__ == "__main__":
    main()
