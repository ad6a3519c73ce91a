#!/usr/bin/env python3
"""Time dlib's detector / 68-point predictor / descriptor (the side-by-side baseline for
crates/face's benches). Prints one JSON object on stdout (milliseconds, median of runs).

Usage: tools/dlib_reference.sh --speed [--runs N]
Image: crates/face/tests/data/astronaut_640x480.png (astronaut.png resized), as the Rust benches.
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


def timeit(f, runs):
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        f()
        ts.append((time.perf_counter() - t) * 1000.0)
    return statistics.median(ts)


def main():
    runs = int(sys.argv[sys.argv.index("--runs") + 1]) if "--runs" in sys.argv else 3
    img640 = np.array(Image.open(ROOT / "crates/face/tests/data/astronaut_640x480.png").convert("RGB"))
    det = dlib.cnn_face_detection_model_v1(str(MODELS / "mmod_human_face_detector.dat"))
    sp68 = dlib.shape_predictor(str(MODELS / "shape_predictor_68_face_landmarks.dat"))
    rec = dlib.face_recognition_model_v1(str(MODELS / "dlib_face_recognition_resnet_model_v1.dat"))
    dets = det(img640, 0)
    box = dets[0].rect if len(dets) else dlib.rectangle(200, 60, 380, 240)
    shape = sp68(img640, box)
    res = {
        "dlib_version": dlib.__version__,
        "image": "astronaut_640x480.png",
        "detector_ms_upsample0": timeit(lambda: det(img640, 0), runs),
        "landmarks68_ms": timeit(lambda: [sp68(img640, box) for _ in range(100)], runs) / 100.0,
        "descriptor_ms": timeit(lambda: rec.compute_face_descriptor(img640, shape, 0, 0.25), runs),
    }
    print(json.dumps(res))


if __name__ == "__main__":
    main()
