"""Compares the label outputs of vapo-synth (`rust_output.npz`) and the numpy peer on the same input.

Usage: python bench/compare_labels.py RUST.npz NUMPY.npz
Prints one JSON line; exits 1 if they disagree beyond what float rounding explains:
  v_ex, v_in, fallback: identical;
  importance: |a - b| <= 1e-6 * max(|b|, 1e-9)  (Rust sums f32 columns in f64 in another order than BLAS);
  selected: identical except where the importances of the swapped keypoints agree to 2e-7 relative.
"""
import json
import sys

import numpy as np


def main():
    a = np.load(sys.argv[1])
    b = np.load(sys.argv[2])
    out = {}
    bad = False
    for key in ("v_ex", "v_in", "fallback"):
        d = int(np.count_nonzero(a[key].astype(np.uint8) != b[key].astype(np.uint8)))
        out[f"{key}_mismatches"] = d
        bad |= d > 0
    ia = a["importance"].astype(np.float64)
    ib = b["importance"].astype(np.float64)
    rel = np.abs(ia - ib) / np.maximum(np.abs(ib), 1e-9)
    out["importance_max_rel_err"] = float(rel.max())
    bad |= out["importance_max_rel_err"] > 1e-6
    sa, sb = a["selected"], b["selected"]
    rows = np.nonzero((sa != sb).any(axis=1))[0]
    unexplained = 0
    for r in rows:
        # Different order only among (near-)ties.
        va = ib[r][sa[r]]
        vb = ib[r][sb[r]]
        if not np.allclose(va, vb, rtol=2e-7, atol=0):
            unexplained += 1
    out["selected_rows_differing"] = int(len(rows))
    out["selected_rows_unexplained"] = unexplained
    bad |= unexplained > 0
    out["agree"] = not bad
    print(json.dumps(out))
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
