#!/usr/bin/env python3
"""Time dlib's face descriptor (the side-by-side baseline of crates/face/benches/descriptor.rs).

Run with the venv of tools/dlib_reference.sh:
    tools/.venv-dlib/bin/python tools/dlib_descriptor_speed.py [--runs N]
Prints one JSON object (milliseconds, median of N runs of 10 calls each):
* descriptor_chip_ms: compute_face_descriptor on a ready 150x150 chip (the network alone),
* descriptor_image_ms: compute_face_descriptor(img, shape, 0, 0.25) (chip extraction + network),
on the reference chip / astronaut image of crates/face/tests/reference.
dlib has no input gradient, so there is no dlib number for forward+backward.
"""
import json
import os
import statistics
import sys
import time
from pathlib import Path

import dlib
import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
HOME = Path(os.environ.get("HIFIHEAD_HOME", Path.home() / ".cache/hifihead"))
MODELS = HOME / "dlib"
REF = ROOT / "crates/face/tests/reference"


def timeit(f, runs, inner=10):
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        for _ in range(inner):
            f()
        ts.append((time.perf_counter() - t) * 1000.0 / inner)
    return statistics.median(ts)


def main():
    runs = int(sys.argv[sys.argv.index("--runs") + 1]) if "--runs" in sys.argv else 5
    rec = dlib.face_recognition_model_v1(str(MODELS / "dlib_face_recognition_resnet_model_v1.dat"))
    sp68 = dlib.shape_predictor(str(MODELS / "shape_predictor_68_face_landmarks.dat"))
    chip = np.array(Image.open(REF / "astronaut_chip0.png").convert("RGB"))
    img = np.array(Image.open(ROOT / "crates/face/tests/data/astronaut.png").convert("RGB"))
    ref = json.load(open(REF / "astronaut.json"))
    shape = sp68(img, dlib.rectangle(*ref["descriptors"][0]["box"]))
    rec.compute_face_descriptor(chip)  # warm-up
    res = {
        "dlib_version": dlib.__version__,
        "descriptor_chip_ms": timeit(lambda: rec.compute_face_descriptor(chip), runs),
        "descriptor_image_ms": timeit(lambda: rec.compute_face_descriptor(img, shape, 0, 0.25), runs),
    }
    print(json.dumps(res))


if __name__ == "__main__":
    main()
