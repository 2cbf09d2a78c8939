"""A three-joint inline rig and a swinging motion on it, shared by the examples.

The examples keep to plain data so they run anywhere: in a DCC, build the same
dicts from the scene's joints (name, parent index, rest offset, rest rotation
as w, x, y, z; per frame the root position and each joint's local rotation).
A model conditioned on the target skeleton ("any") accepts such a rig; models
trained for one skeleton pair want that pair's skeletons.
"""

import math

SOURCE = {"joints": [
    {"name": "Hips", "parent": -1, "rest_translation": [0, 95, 0]},
    {"name": "Spine", "parent": 0, "rest_translation": [0, 10, 0]},
    {"name": "Head", "parent": 1, "rest_translation": [0, 50, 0]},
]}

TARGET = {"joints": [
    {"name": "Hips", "parent": -1, "rest_translation": [0, 80, 0]},
    {"name": "Spine", "parent": 0, "rest_translation": [0, 8, 0]},
    {"name": "Head", "parent": 1, "rest_translation": [0, 40, 0]},
]}


def swing_frames(count, fps=30.0):
    """`count` frames: the spine swings about Z, the root walks along +Z."""
    frames = []
    for i in range(count):
        angle = 0.3 * math.sin(2 * math.pi * i / fps)
        q = [math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)]
        frames.append({"root_translation": [0, 95, 2.0 * i],
                       "rotations": [[1, 0, 0, 0], q, [1, 0, 0, 0]]})
    return frames
