#!/usr/bin/env python3
"""Fails when a crate depends on a crate below it in ARCHITECTURE.md's list.

The crate order is the pipeline order (DESIGN §2): a crate may depend only on crates
listed above it; `pipeline` and `cli` come last and may use all. Reads the table rows
"| `name` | ..." of ARCHITECTURE.md and the workspace graph from `cargo metadata`.
Normal and build dependencies count; dev-dependencies (tests, benches) are not checked.
"""
import json
import re
import subprocess
import sys
from pathlib import Path

root = Path(__file__).resolve().parent.parent
order = re.findall(r"^\|\s*`([a-z0-9_-]+)`\s*\|", (root / "ARCHITECTURE.md").read_text(), re.M)
rank = {f"hifihead-{name}": i for i, name in enumerate(order)}
meta = json.loads(
    subprocess.run(
        ["cargo", "metadata", "--no-deps", "--format-version", "1"],
        cwd=root, check=True, capture_output=True, text=True,
    ).stdout
)
errors = []
for pkg in meta["packages"]:
    name = pkg["name"]
    if name not in rank:
        if name.startswith("hifihead-"):
            errors.append(f"{name} is not listed in ARCHITECTURE.md")
        continue
    for dep in pkg["dependencies"]:
        if dep.get("kind") == "dev" or dep["name"] not in rank:
            continue
        if rank[dep["name"]] >= rank[name]:
            errors.append(f"{name} depends on {dep['name']}, which is not above it in ARCHITECTURE.md")
if errors:
    print("dependency direction check failed:", *errors, sep="\n  ", file=sys.stderr)
    sys.exit(1)
print(f"dependency direction ok ({len(rank)} crates)")
