#!/usr/bin/env python3
"""dlib (hifihead landmarks) vs ground-truth 2D landmarks on the frontal frames of a
synthetic capture: |yaw|, |pitch| < 10 deg, no blink / mouth-open / blur.

usage: synth_landmark_error.py HIFIHEAD_BIN CAPTURE [CAPTURE ...]
Prints per capture: frames, mean px, eyes (36-47) px, mean detector score."""
import json, math, subprocess, sys

def main():
    exe, caps = sys.argv[1], sys.argv[2:]
    for cap in caps:
        frames = json.load(open(f"{cap}/gt/frames.json"))
        sel = [t for t in frames if abs(t["yaw_deg"]) < 10 and abs(t["pitch_deg"]) < 10
               and t["blink"] == 0 and t["mouth_open"] == 0 and t["blur"] == 0 and t["landmarks"]]
        if not sel:
            print(cap, "no frontal frames with landmarks"); continue
        paths = [f"{cap}/color/{t['frame']:06d}.jpg" for t in sel]
        out = json.loads(subprocess.run([exe, "--json", "landmarks", *paths], capture_output=True, check=True).stdout)
        errs, eyes, scores, miss = [], [], [], 0
        for t, im in zip(sel, out["images"]):
            if not im["faces"]:
                miss += 1; continue
            f = max(im["faces"], key=lambda f: f["score"] or 0)
            scores.append(f["score"])
            d = [math.dist(p, q) for p, q in zip(f["landmarks"], t["landmarks"])]
            errs.append(sum(d) / 68); eyes.append(sum(d[36:48]) / 12)
        n = len(errs)
        print(f"{cap}: {n} frontal frames ({miss} no face), mean {sum(errs)/n:.2f} px, eyes {sum(eyes)/n:.2f} px, "
              f"score {sum(scores)/n:.3f} (min {min(scores):.3f})")

main()
