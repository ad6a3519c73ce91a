#!/usr/bin/env python3
"""Reference numbers from dlib's own Python wheel, for crates/face's agreement tests.

Run through tools/dlib_reference.sh (it builds the throw-away virtualenv). Writes one JSON
file per test image into crates/face/tests/reference/:

* detections of `cnn_face_detection_model_v1` for upsample 0 and 1 (box + confidence),
* 68- and 5-point landmarks of `shape_predictor` for every upsample-0 detection and for a
  fixed extra box,
* 128-D descriptors of `face_recognition_model_v1.compute_face_descriptor` (from the
  image + 68-point shape, num_jitters 0, padding 0.25) with the chip details, and the
  150x150 chip of `get_face_chip` (as a PNG next to the JSON).

Models come from $HIFIHEAD_HOME/dlib (default ~/.cache/hifihead/dlib), as installed by
`hifihead setup`. Images: the committed crates/face/tests/data/astronaut.png and, when
present, ../shared/data/iphone-truedepth-frame/image_0.jpg (read in place, not copied).
"""
import hashlib
import json
import os
import sys
from pathlib import Path

import dlib
import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "crates/face/tests/reference"
HOME = Path(os.environ.get("HIFIHEAD_HOME", Path.home() / ".cache/hifihead"))
MODELS = HOME / "dlib"

DATA = ROOT / "crates/face/tests/data"

IMAGES = [
    ("astronaut", DATA / "astronaut.png", [120.0, 40.0, 300.0, 220.0]),
    # Derived from the public-domain astronaut.png by make_derived_images():
    ("astronaut_small", DATA / "astronaut_small.png", [60.0, 20.0, 110.0, 70.0]),
    ("astronaut_pair", DATA / "astronaut_pair.png", [100.0, 40.0, 180.0, 120.0]),
    ("no_face", DATA / "no_face.png", [20.0, 20.0, 120.0, 120.0]),
    ("iphone_frame", ROOT.parent / "shared/data/iphone-truedepth-frame/image_0.jpg", [30.0, 80.0, 140.0, 190.0]),
]


def rect_list(r):
    return [r.left(), r.top(), r.right(), r.bottom()]


def shape_list(s):
    return [[float(s.part(i).x), float(s.part(i).y)] for i in range(s.num_parts)]


def make_derived_images():
    """Small (face ~35 px: needs upsampling), two faces (original + mirror), no face."""
    src = Image.open(DATA / "astronaut.png").convert("RGB")
    if not (DATA / "astronaut_small.png").exists():
        src.resize((192, 192), Image.BILINEAR).save(DATA / "astronaut_small.png")
    if not (DATA / "astronaut_pair.png").exists():
        pair = Image.new("RGB", (1024, 512))
        pair.paste(src, (0, 0))
        pair.paste(src.transpose(Image.FLIP_LEFT_RIGHT), (512, 0))
        pair.resize((640, 320), Image.BILINEAR).save(DATA / "astronaut_pair.png")
    if not (DATA / "no_face.png").exists():
        src.crop((262, 262, 512, 512)).save(DATA / "no_face.png")


def main():
    make_derived_images()
    det = dlib.cnn_face_detection_model_v1(str(MODELS / "mmod_human_face_detector.dat"))
    sp68 = dlib.shape_predictor(str(MODELS / "shape_predictor_68_face_landmarks.dat"))
    sp5 = dlib.shape_predictor(str(MODELS / "shape_predictor_5_face_landmarks.dat"))
    rec = dlib.face_recognition_model_v1(str(MODELS / "dlib_face_recognition_resnet_model_v1.dat"))
    OUT.mkdir(parents=True, exist_ok=True)
    for name, path, extra_box in IMAGES:
        if not path.is_file():
            print(f"skip {name}: {path} absent", file=sys.stderr)
            continue
        img = np.array(Image.open(path).convert("RGB"))
        out = {
            "dlib_version": dlib.__version__,
            "image": os.path.relpath(path, ROOT),
            "width": int(img.shape[1]),
            "height": int(img.shape[0]),
            # JPEG decoders differ by a few grey levels: tests are strict only when
            # their decoded pixels have this hash (always for PNG).
            "pixels_sha256": hashlib.sha256(np.ascontiguousarray(img).tobytes()).hexdigest(),
            "detections": {},
            "landmarks": [],
            "descriptors": [],
        }
        for up in (0, 1):
            out["detections"][str(up)] = [
                {"box": rect_list(d.rect), "score": float(d.confidence)} for d in det(img, up)
            ]
        boxes = [d["box"] for d in out["detections"]["0"]]
        boxes.append([int(v) for v in extra_box])
        for i, b in enumerate(boxes):
            r = dlib.rectangle(*b)
            s68 = sp68(img, r)
            s5 = sp5(img, r)
            out["landmarks"].append(
                {"box": b, "landmarks68": shape_list(s68), "landmarks5": shape_list(s5)}
            )
            if i < len(boxes) - 1:
                d68 = rec.compute_face_descriptor(img, s68, 0, 0.25)
                d5 = rec.compute_face_descriptor(img, s5, 0, 0.25)
                chip_det = dlib.get_face_chip_details(s68, 150, 0.25)
                chip = dlib.get_face_chip(img, s68, 150, 0.25)
                chip_png = f"{name}_chip{i}.png"
                Image.fromarray(chip).save(OUT / chip_png)
                d_chip = rec.compute_face_descriptor(chip)
                out["descriptors"].append(
                    {
                        "box": b,
                        "padding": 0.25,
                        "chip_size": 150,
                        "chip_rect": [chip_det.rect.left(), chip_det.rect.top(), chip_det.rect.right(), chip_det.rect.bottom()],
                        "chip_angle": chip_det.angle,
                        "chip_png": chip_png,
                        "descriptor68": [float(v) for v in d68],
                        "descriptor5": [float(v) for v in d5],
                        "descriptor_of_chip": [float(v) for v in d_chip],
                    }
                )
        with open(OUT / f"{name}.json", "w") as f:
            json.dump(out, f, indent=1)
        print(f"wrote {OUT / (name + '.json')}: {len(boxes) - 1} faces", file=sys.stderr)


if __name__ == "__main__":
    main()
