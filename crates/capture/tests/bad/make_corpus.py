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
            z.writestr(zipfile.ZipInfo(n, date_time=(1980, 1, 1, 0, 0, 0)), data)  # reproducible bytes


def write(name, data):
    with open(os.path.join(HERE, name), "wb") as f:
        f.write(data)


def folder(name, files):
    d = os.path.join(HERE, name)
    os.makedirs(d, exist_ok=True)
    for n, data in files.items():
        os.makedirs(os.path.dirname(os.path.join(d, n)), exist_ok=True)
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

# --- issue 13's list: wrong sizes, NaN/negative depth, truncated archives, huge declared
# sizes, a capture.json that lies about its frames (each is also built through the CLI:
# crates/cli/tests/bad_captures.rs).
import zlib


def png(w, h, channels, depth16, value):
    """A valid PNG (8-bit RGB or 16-bit grey) filled with `value`, stdlib only."""
    colour_type = 2 if channels == 3 else 0
    bps = 2 if depth16 else 1
    row = (struct.pack(">H", value) if depth16 else bytes([value])) * channels * w
    raw = b"".join(b"\x00" + row for _ in range(h))
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", w, h, 16 if depth16 else 8, colour_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


def npy_f4(h, w, values):
    hdr = ("{'descr': '<f4', 'fortran_order': False, 'shape': (%d, %d), }" % (h, w)).encode()
    hdr += b" " * ((64 - (10 + len(hdr) + 1) % 64) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(hdr)) + hdr + b"".join(struct.pack("<f", v) for v in values)


FR = [{"color": "color/0.png", "depth": "depth/0.png", "t_s": 0.0}]
# Colour 8×6 where capture.json's intrinsics say 16×12.
folder("folder_wrong_size", {"capture.json": json.dumps(dict(HDR, frames=FR)),
                             "color/0.png": png(8, 6, 3, False, 128), "depth/0.png": png(16, 12, 1, True, 500)})
# capture.json lists three frames; only frame 0 is there.
folder("folder_lying_frames", {
    "capture.json": json.dumps(dict(HDR, frames=[{"color": f"color/{i}.png", "depth": f"depth/{i}.png", "t_s": i / 30}
                                                 for i in range(3)])),
    "color/0.png": png(16, 12, 3, False, 128), "depth/0.png": png(16, 12, 1, True, 500)})
# Depth that is all zero (the PNG code for invalid) in a canonical folder.
folder("folder_zero_depth", {"capture.json": json.dumps(dict(HDR, frames=FR)),
                             "color/0.png": png(16, 12, 3, False, 128), "depth/0.png": png(16, 12, 1, True, 0)})
# Single frames whose depth .npy is all NaN / all negative.
K = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(k_hdr)) + k_hdr + struct.pack("<9d", 20, 0, 7.5, 0, 20, 5.5, 0, 0, 1)
folder("single_nan_depth", {"image_0.png": png(16, 12, 3, False, 128),
                            "depth_0.npy": npy_f4(12, 16, [float("nan")] * 192), "intrinsic_0.npy": K})
folder("single_negative_depth", {"image_0.png": png(16, 12, 3, False, 128),
                                 "depth_0.npy": npy_f4(12, 16, [-0.4] * 192), "intrinsic_0.npy": K})
# A Record3D archive cut short (its central directory is gone).
r3d("_whole.r3d", [("metadata", json.dumps(META)), ("rgbd/0.jpg", b"\xff\xd8\xff" + bytes(range(256)) * 8),
                   ("rgbd/0.depth", BAD_LZ * 64)])
whole = open(os.path.join(HERE, "_whole.r3d"), "rb").read()
os.remove(os.path.join(HERE, "_whole.r3d"))
write("truncated.r3d", whole[: len(whole) * 2 // 3])
# An archive whose metadata entry declares 4 GiB unpacked (the 512 MiB limit, DESIGN §10).
r3d("huge_entry.r3d", [("metadata", json.dumps(META)), ("rgbd/0.jpg", b"x")])
data = bytearray(open(os.path.join(HERE, "huge_entry.r3d"), "rb").read())
for sig, off in ((b"PK\x03\x04", 22), (b"PK\x01\x02", 24)):  # uncompressed size: local, central
    i = data.find(sig)
    data[i + off:i + off + 4] = struct.pack("<I", 0xFFFFFF00)
write("huge_entry.r3d", bytes(data))
