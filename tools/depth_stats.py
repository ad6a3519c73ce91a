#!/usr/bin/env python3
"""Depth statistics of a real TrueDepth frame (.npy, metres) or a synthetic capture
frame (16-bit PNG depth via `capture.json`'s unit), pure Python (no numpy).

usage: depth_stats.py FILE.npy | CAPTURE_DIR FRAME
Face region: valid depth within 0.15 m of the nearest valid 5th-percentile depth, plus
holes enclosed by it (any invalid pixel whose 4 axis-rays all hit the face within 40 px).
Prints: size, face pixels, hole fraction inside the face, hole fraction on the face's
boundary band (3 px), noise = robust std (1.4826 MAD) of the second difference
d(x-1)-2d(x)+d(x+1) over face pixels /sqrt(6), distinct depth steps (quantisation)."""
import json, math, struct, sys, zlib

def read_npy(p):
    b = open(p, "rb").read()
    assert b[:6] == b"\x93NUMPY"
    hl = struct.unpack("<H", b[8:10])[0]
    hdr = b[10:10 + hl].decode()
    shape = tuple(int(s) for s in hdr.split("'shape': (")[1].split(")")[0].split(",") if s.strip())
    data = b[10 + hl:]
    n = shape[0] * shape[1]
    vals = struct.unpack(f"<{n}f", data[:4 * n])
    h, w = shape
    return w, h, [v if (v == v and v > 0) else None for v in vals]

def read_png16(p, unit):
    b = open(p, "rb").read()
    pos, idat, w = 8, b"", 0
    while pos < len(b):
        ln = struct.unpack(">I", b[pos:pos + 4])[0]; typ = b[pos + 4:pos + 8]; d = b[pos + 8:pos + 8 + ln]
        if typ == b"IHDR":
            w, h, bd, ct = struct.unpack(">IIBB", d[:10]); assert bd == 16 and ct == 0, (bd, ct)
        elif typ == b"IDAT":
            idat += d
        pos += 12 + ln
    raw = zlib.decompress(idat); stride = 2 * w; out = []; prev = bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]; line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - 2] if i >= 2 else 0; up = prev[i]; c = prev[i - 2] if i >= 2 else 0
            if f == 1: line[i] = (line[i] + a) & 255
            elif f == 2: line[i] = (line[i] + up) & 255
            elif f == 3: line[i] = (line[i] + (a + up) // 2) & 255
            elif f == 4:
                pa, pb, pc = abs(up - c), abs(a - c), abs(a + up - 2 * c)
                pr = a if pa <= pb and pa <= pc else (up if pb <= pc else c)
                line[i] = (line[i] + pr) & 255
        prev = line
        out += [(line[2 * x] << 8 | line[2 * x + 1]) * unit or None for x in range(w)]
    return w, h, out

def stats(w, h, d):
    valid = sorted(v for v in d if v)
    near = valid[len(valid) // 20]
    face = [bool(v and v < near + 0.15) for v in d]
    def enclosed(x, y):
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            ok = False
            for k in range(1, 40):
                xx, yy = x + dx * k, y + dy * k
                if not (0 <= xx < w and 0 <= yy < h): break
                if face[yy * w + xx]: ok = True; break
            if not ok: return False
        return True
    region = [face[i] or (d[i] is None and enclosed(i % w, i // w)) for i in range(w * h)]
    nreg = sum(region); holes = sum(1 for i in range(w * h) if region[i] and not face[i])
    band = [i for i in range(w * h) if region[i] and any(
        not region[(i // w + dy) * w + i % w + dx] for dx in (-3, 0, 3) for dy in (-3, 0, 3)
        if 0 <= i % w + dx < w and 0 <= i // w + dy < h)]
    band_holes = sum(1 for i in band if not face[i])
    sec = []
    for y in range(h):
        for x in range(1, w - 1):
            i = y * w + x
            if face[i] and face[i - 1] and face[i + 1]:
                s = d[i - 1] - 2 * d[i] + d[i + 1]
                if abs(s) < 0.01: sec.append(s)
    sec.sort(); med = sec[len(sec) // 2]
    mad = sorted(abs(s - med) for s in sec)[len(sec) // 2]
    steps = sorted(set(round(v, 6) for i, v in enumerate(d) if face[i]))
    dq = sorted(b - a for a, b in zip(steps, steps[1:]))
    print(f"{w}x{h}: face {nreg} px ({nreg / (w * h):.1%} of the image), holes inside {holes / nreg:.2%}, "
          f"holes on the 3-px boundary band {band_holes / max(1, len(band)):.1%}, "
          f"noise {1.4826 * mad / math.sqrt(6) * 1000:.2f} mm (2nd-diff), face depth {near:.3f}-{near + 0.15:.3f} m, "
          f"smallest depth step {dq[0] * 1000 if dq else float('nan'):.3f} mm")

if sys.argv[1].endswith(".npy"):
    stats(*read_npy(sys.argv[1]))
else:
    cap = json.load(open(f"{sys.argv[1]}/capture.json"))
    f = cap["frames"][int(sys.argv[2])]
    stats(*read_png16(f"{sys.argv[1]}/{f['depth']}", cap["depth_unit_m"]))
