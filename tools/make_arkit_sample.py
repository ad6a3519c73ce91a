#!/usr/bin/env python3
"""Writes a SYNTHETIC ARKit blendshape recording in Live Link Face's CSV layout
(Timecode HH:MM:SS:FF.fff at 60 fps, BlendShapeCount, the 52 blendshapes with Live Link
Face's capitalised names, then head and eye rotations): two seconds of a face that
blinks, opens the jaw, smiles and raises the brows. Generated, not captured from a
person; used by the rig tests, `.ci/run` and the README's animate example.

    python3 tools/make_arkit_sample.py crates/rig/tests/data/arkit_sample.csv
"""
import math
import sys

NAMES = [
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft",
    "eyeSquintLeft", "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight",
    "eyeLookOutRight", "eyeLookUpRight", "eyeSquintRight", "eyeWideRight", "jawForward",
    "jawLeft", "jawRight", "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthLeft",
    "mouthRight", "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight",
    "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft",
    "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft",
    "mouthUpperUpRight", "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft",
    "browOuterUpRight", "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "noseSneerLeft",
    "noseSneerRight", "tongueOut",
]
EXTRA = ["HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
         "RightEyeYaw", "RightEyePitch", "RightEyeRoll"]


def bump(t, centre, width):
    return math.exp(-((t - centre) / width) ** 2)


def main(path):
    fps, seconds = 60, 2.0
    rows = []
    for k in range(int(fps * seconds) + 1):
        t = k / fps
        w = dict.fromkeys(NAMES, 0.0)
        blink = bump(t, 0.35, 0.06) + bump(t, 1.6, 0.06)
        w["eyeBlinkLeft"] = w["eyeBlinkRight"] = min(1.0, blink)
        w["jawOpen"] = 0.6 * bump(t, 0.9, 0.18)
        w["mouthSmileLeft"] = w["mouthSmileRight"] = 0.8 * bump(t, 1.35, 0.2)
        w["browInnerUp"] = 0.7 * bump(t, 1.1, 0.25)
        w["mouthClose"] = 0.3 * bump(t, 0.9, 0.18)
        frames = k % fps
        secs = 10 + k // fps
        code = f"12:00:{secs:02d}:{frames:02d}.000"
        head = [0.05 * math.sin(2 * math.pi * t / seconds), 0.0, 0.0] + [0.0] * 6
        rows.append([code, str(len(NAMES))] + [f"{w[n]:.5f}" for n in NAMES] + [f"{v:.5f}" for v in head])
    header = ["Timecode", "BlendShapeCount"] + [n[0].upper() + n[1:] for n in NAMES] + EXTRA
    with open(path, "w", newline="") as f:
        f.write(",".join(header) + "\n")
        for r in rows:
            f.write(",".join(r) + "\n")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "arkit_sample.csv")
