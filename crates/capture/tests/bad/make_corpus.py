#!/usr/bin/env python3
"""Regenerates the hand-made broken captures in this folder (stdlib only).

Every entry must make `open_capture(..)` or `load_all()` fail with an error naming it
(tests/bad_inputs.rs). Run: python3 make_corpus.py
"""
import json, os, struct, zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
META = {"w": 16, "h": 12, "K": [20, 0, 0, 0, 20, 0, 7.5, 5.5, 1], "dw": 8, "dh": 6, "fps": 30}
# A truncated LZFSE block: the magic of a compressed block and nothing else.
BAD_LZ = b"bvx2" + b"\x00" * 5


def r3d(name, entries):
    with zipfile.ZipFile(os.path.join(HERE, name), "w") as z:
        for n, data in entries:
            z.writestr(n, data)


def write(name, data):
    with open(os.path.join(HERE, name), "wb") as f:
        f.write(data)


def folder(name, files):
    d = os.path.join(HERE, name)
    os.makedirs(d, exist_ok=True)
    for n, data in files.items():
        with open(os.path.join(d, n), "wb") as f:
            f.write(data if isinstance(data, bytes) else data.encode())


write("empty.r3d", b"")
write("not_a_zip.r3d", b"this is not a zip archive\n")
r3d("no_metadata.r3d", [("rgbd/0.jpg", b"\xff\xd8\xff"), ("rgbd/0.depth", BAD_LZ)])
r3d("bad_k.r3d", [("metadata", json.dumps(dict(META, K=[1, 2, 3]))), ("rgbd/0.jpg", b"x"), ("rgbd/0.depth", BAD_LZ)])
r3d("bad_metadata_json.r3d", [("metadata", "{not json"), ("rgbd/0.jpg", b"x"), ("rgbd/0.depth", BAD_LZ)])
r3d("path_traversal.r3d", [("metadata", json.dumps(META)), ("../evil", b"x"), ("rgbd/0.jpg", b"x")])
r3d("absolute_path.r3d", [("metadata", json.dumps(META)), ("/etc/evil", b"x"), ("rgbd/0.jpg", b"x")])
r3d("missing_depth.r3d", [("metadata", json.dumps(META)), ("rgbd/0.jpg", b"\xff\xd8\xff")])
r3d("garbage_jpeg.r3d", [("metadata", json.dumps(META)), ("rgbd/0.jpg", b"\xff\xd8\xffgarbage"), ("rgbd/0.depth", BAD_LZ)])
r3d("huge_depth_dims.r3d", [("metadata", json.dumps(dict(META, dw=100000, dh=6))), ("rgbd/0.jpg", b"x"), ("rgbd/0.depth", BAD_LZ)])
r3d("no_frames.r3d", [("metadata", json.dumps(META))])
HDR = {"format": "hifihead-capture", "version": 1,
       "intrinsics": {"fx": 20, "fy": 20, "cx": 7.5, "cy": 5.5, "width": 16, "height": 12}, "depth_unit_m": 0.001}
folder("folder_bad_json", {"capture.json": "{\"format\": \"hifihead-capture\", "})
folder("folder_escape", {"capture.json": json.dumps(dict(HDR, frames=[{"color": "../../x.jpg", "depth": "d.png"}]))})
folder("folder_wrong_format", {"capture.json": json.dumps(dict(HDR, format="other", frames=[]))})
folder("folder_missing_color", {"capture.json": json.dumps(dict(HDR, frames=[{"color": "color/0.jpg", "depth": "depth/0.png"}]))})
folder("folder_huge_image", {"capture.json": json.dumps(dict(HDR, intrinsics=dict(HDR["intrinsics"], width=90000), frames=[{"color": "c.jpg", "depth": "d.png"}]))})
npy_hdr = b"{'descr': '<f4', 'fortran_order': False, 'shape': (256, 192), }"
npy = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(npy_hdr)) + npy_hdr + b"\x00" * 10
k_hdr = b"{'descr': '<f8', 'fortran_order': False, 'shape': (3, 3), }"
k = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(k_hdr)) + k_hdr + struct.pack("<9d", 200, 0, 96, 0, 200, 124, 0, 0, 1)
folder("single_truncated_npy", {"image_0.jpg": b"\xff\xd8\xffnot a jpeg", "depth_0.npy": npy, "intrinsic_0.npy": k})
folder("hifi3d_bad_line", {"img_names.txt": "only_one_field\n"})
