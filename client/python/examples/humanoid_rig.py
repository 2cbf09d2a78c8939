"""A humanoid rig in plain data and a walk on it, shared by the examples.

The 22 joints every humanoid maps onto, with Mixamo's names (the server maps
Mixamo, CMU-style, Bandai, CC3 and other names itself), Y up, facing +Z, in
centimetres, standing on Y = 0; SOURCE and TARGET differ in proportions (the
target has shorter legs and longer arms). In a DCC, build the same dicts from
the scene's joints (name, parent index, rest offset from the parent, rest
rotation as w, x, y, z); per frame send the root position and each joint's
local rotation.
"""

import math

# name, parent name, rest offset from the parent (x, y, z) before scaling.
_JOINTS = [
    ("Hips", None, (0, 94, 0)),
    ("Spine", "Hips", (0, 10, 0)), ("Spine1", "Spine", (0, 12, 0)),
    ("Spine2", "Spine1", (0, 12, 0)), ("Neck", "Spine2", (0, 16, 0)),
    ("Head", "Neck", (0, 10, 0)),
    ("LeftUpLeg", "Hips", (9, -6, 0)), ("LeftLeg", "LeftUpLeg", (0, -42, 0)),
    ("LeftFoot", "LeftLeg", (0, -40, 0)), ("LeftToeBase", "LeftFoot", (0, -6, 14)),
    ("RightUpLeg", "Hips", (-9, -6, 0)), ("RightLeg", "RightUpLeg", (0, -42, 0)),
    ("RightFoot", "RightLeg", (0, -40, 0)), ("RightToeBase", "RightFoot", (0, -6, 14)),
    ("LeftShoulder", "Spine2", (4, 12, 0)), ("LeftArm", "LeftShoulder", (14, 0, 0)),
    ("LeftForeArm", "LeftArm", (28, 0, 0)), ("LeftHand", "LeftForeArm", (26, 0, 0)),
    ("RightShoulder", "Spine2", (-4, 12, 0)), ("RightArm", "RightShoulder", (-14, 0, 0)),
    ("RightForeArm", "RightArm", (-28, 0, 0)), ("RightHand", "RightForeArm", (-26, 0, 0)),
]
_NAMES = [name for name, _, _ in _JOINTS]
_LEGS = {"LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
         "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"}
_ARMS = {"LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand"}


def _rig(leg_scale, arm_scale):
    joints = []
    for name, parent, offset in _JOINTS:
        scale = leg_scale if name in _LEGS else arm_scale if name in _ARMS else 1.0
        if name == "Hips":  # the hips stand on the legs
            offset = (0, offset[1] * leg_scale, 0)
        joints.append({"name": name, "parent": -1 if parent is None else _NAMES.index(parent),
                       "rest_translation": [c * scale for c in offset]})
    return {"joints": joints}


SOURCE = _rig(1.0, 1.0)
TARGET = _rig(0.85, 1.1)


def _about_x(angle):
    return [math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0]


def walk_frames(count, fps=30.0, hips_height=94.0):
    """`count` frames of a walk along +Z at 1 m/s (a step per half second):
    thighs and arms swing, knees bend on the swinging leg."""
    frames = []
    for i in range(count):
        phase = 2 * math.pi * i / fps  # one stride per second
        swing = 0.4 * math.sin(phase)
        rotations = [[1.0, 0.0, 0.0, 0.0] for _ in _NAMES]
        rotations[_NAMES.index("LeftUpLeg")] = _about_x(-swing)
        rotations[_NAMES.index("RightUpLeg")] = _about_x(swing)
        rotations[_NAMES.index("LeftLeg")] = _about_x(0.6 * max(0.0, math.cos(phase)))
        rotations[_NAMES.index("RightLeg")] = _about_x(0.6 * max(0.0, -math.cos(phase)))
        rotations[_NAMES.index("LeftArm")] = [math.cos(swing / 2), 0.0, math.sin(swing / 2), 0.0]
        rotations[_NAMES.index("RightArm")] = [math.cos(swing / 2), 0.0, math.sin(swing / 2), 0.0]
        bob = 2.0 * (1 - abs(math.cos(phase)))
        frames.append({"root_translation": [0.0, hips_height - bob, 100.0 * i / fps],
                       "rotations": rotations})
    return frames
