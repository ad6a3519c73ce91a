"""Writes crates/morph/tests/data/scipy_fixture.mat with scipy.io.savemat, to prove
that our MAT v5 reader (crates/morph/src/mat5.rs) reads files written by another
implementation. Run through tools/make_mat_fixture.sh (throw-away venv)."""
import os
import sys

import numpy as np
import scipy.io

out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
    os.path.dirname(__file__), "..", "crates", "morph", "tests", "data", "scipy_fixture.mat")
data = {
    "double_2x3": np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]),
    "single_row": np.array([[0.5, 1.5, -2.0]], dtype=np.float32),
    "int32_col": np.array([[-7], [0], [7]], dtype=np.int32),
    "uint8_vals": np.array([[0, 128, 255]], dtype=np.uint8),
    "nd_2x2x2": np.arange(8, dtype=np.float64).reshape(2, 2, 2),
    "label": "hifihead",
    "info": {"scale": 2.5, "name": "fixture"},
    "compressed_big": np.arange(3000, dtype=np.float64).reshape(1, 3000),
}
scipy.io.savemat(out, data, do_compression=True, format="5")
print("wrote", out, os.path.getsize(out), "bytes")
