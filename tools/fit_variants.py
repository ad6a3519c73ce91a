#!/usr/bin/env python3
"""Geometry error of `hifihead build` variants on synthetic captures (issue 10).

Usage: tools/fit_variants.py OUTROOT CAPTURE... [--variants full,refine_none,...]
Runs `hifihead build CAPTURE -o OUTROOT/<capture>/<variant>` for each variant and
`hifihead eval --json` against the capture's ground truth, and prints a markdown
table of the mean face error (mm) with the build time. Make captures with
`hifihead synth` (model subjects: --seed S; external meshes: --subject MESH).
"""
import json, os, subprocess, sys, time

BIN = os.environ.get("HIFIHEAD", "target/release/hifihead")
VARIANTS = {
    "full": [],
    "refine_none": ["--refine", "none"],
    "no_id": ["--losses", "rgb,dep,lan,reg"],
    "rgb_only": ["--losses", "rgb,id,lan,reg", "--refine", "none"],   # GANFIT-like
    "face2face": ["--losses", "rgb,lan,reg", "--refine", "none"],      # Face2Face-like
    "thies2015": ["--losses", "rgb,dep,lan,reg", "--refine", "none"],  # RGB-D, no identity
    "single_view": ["--views", "1"],
    "no_initial_fit": ["--no-initial-fit"],
    "lan_only": ["--losses", "lan,reg", "--refine", "none"],
}

def main():
    args = sys.argv[1:]
    variants = list(VARIANTS)
    if "--variants" in args:
        i = args.index("--variants")
        variants = args[i + 1].split(",")
        del args[i:i + 2]
    out_root, captures = args[0], args[1:]
    rows = []
    for cap in captures:
        name = os.path.basename(cap.rstrip("/"))
        row = {"subject": name}
        for v in variants:
            out = os.path.join(out_root, name, v)
            t = time.time()
            b = subprocess.run([BIN, "build", cap, "-o", out, "--force", "--no-debug", "--json"] + VARIANTS[v],
                               capture_output=True, text=True)
            dt = time.time() - t
            if b.returncode != 0:
                row[v] = f"fail ({b.returncode})"
                print(b.stderr[-600:], file=sys.stderr)
                continue
            e = subprocess.run([BIN, "eval", out, "--gt", cap, "--json"], capture_output=True, text=True)
            g = json.loads(e.stdout)["geometry"]
            rep = json.loads(b.stdout)
            row[v] = f"{g['mean_mm']:.3f}"
            row[v + "_s"] = f"{rep['timings_s']['total']:.1f}"
            print(name, v, g["mean_mm"], g.get("reverse", {}).get("mean_mm"), f"{dt:.1f}s", file=sys.stderr)
        rows.append(row)
    print("| subject | " + " | ".join(variants) + " |")
    print("|---|" + "---|" * len(variants))
    for r in rows:
        print(f"| {r['subject']} | " + " | ".join(r.get(v, "") for v in variants) + " |")

if __name__ == "__main__":
    main()
