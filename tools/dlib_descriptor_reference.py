#!/usr/bin/env python3
"""Extra descriptor reference for crates/face (face chips that dlib extracts through its
image pyramid, i.e. chip rectangles above ~300 px).

Run with the venv of tools/dlib_reference.sh:
    tools/.venv-dlib/bin/python tools/dlib_descriptor_reference.py
Writes crates/face/tests/reference/astronaut_x3.json and astronaut_x3_chip.png: the
committed astronaut.png enlarged 3x by pixel replication (numpy.repeat; the Rust test
rebuilds the same image), dlib's 68 landmarks in the 3x detection box of astronaut.json,
the chip details, dlib's 150x150 chip, and the descriptors of the image+shape and of
the chip.
"""
import json
import os
from pathlib import Path

import dlib
import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
HOME = Path(os.environ.get("HIFIHEAD_HOME", Path.home() / ".cache/hifihead"))
MODELS = HOME / "dlib"
OUT = ROOT / "crates/face/tests/reference"


def main():
    sp68 = dlib.shape_predictor(str(MODELS / "shape_predictor_68_face_landmarks.dat"))
    rec = dlib.face_recognition_model_v1(str(MODELS / "dlib_face_recognition_resnet_model_v1.dat"))
    img = np.array(Image.open(ROOT / "crates/face/tests/data/astronaut.png").convert("RGB"))
    big = np.ascontiguousarray(img.repeat(3, axis=0).repeat(3, axis=1))
    box = json.load(open(OUT / "astronaut.json"))["descriptors"][0]["box"]
    box3 = [3 * box[0], 3 * box[1], 3 * box[2] + 2, 3 * box[3] + 2]
    shape = sp68(big, dlib.rectangle(*box3))
    det = dlib.get_face_chip_details(shape, 150, 0.25)
    chip = dlib.get_face_chip(big, shape, 150, 0.25)
    Image.fromarray(chip).save(OUT / "astronaut_x3_chip.png")
    out = {
        "dlib_version": dlib.__version__,
        "image": "crates/face/tests/data/astronaut.png, each pixel repeated 3x3",
        "box": box3,
        "landmarks68": [[float(shape.part(i).x), float(shape.part(i).y)] for i in range(68)],
        "chip_rect": [det.rect.left(), det.rect.top(), det.rect.right(), det.rect.bottom()],
        "chip_angle": det.angle,
        "chip_png": "astronaut_x3_chip.png",
        "descriptor68": [float(v) for v in rec.compute_face_descriptor(big, shape, 0, 0.25)],
        "descriptor_of_chip": [float(v) for v in rec.compute_face_descriptor(chip)],
    }
    with open(OUT / "astronaut_x3.json", "w") as f:
        json.dump(out, f, indent=1)
    print(f"wrote {OUT / 'astronaut_x3.json'}: chip rect {out['chip_rect']}")


if __name__ == "__main__":
    main()
