#!/usr/bin/env python3
"""Checks `clem fit` against scipy.optimize.least_squares on the same data.

For each test profile (synthetic C-LEM and continuum profiles with 1 % noise, written as
CSV), runs `clem fit --profile FILE --model M --json` and fits the same model with scipy's
least_squares (trust-region reflective, many starting points), then compares the RMSE.
clem passes when its RMSE is within 1 % of scipy's (or better).

    pip install numpy scipy
    cargo build --release
    python3 scripts/fit_vs_scipy.py [--clem target/release/clem]
"""
import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.special import k0

R = 15.0


def clem_w(p, r):
    a, c1, c2 = p
    f = a * r**3 / 6 - c1 * r**2 / 2 + c1 * r + c2
    return np.exp(np.minimum(f, 30.0))


def continuum_w(p, r):
    lam, a = np.exp(p)
    return np.where(r <= a, 1.0, k0(np.maximum(r, a) / lam) / k0(a / lam))


def best_scipy(model, r, y):
    if model == "clem":
        fun = lambda p: clem_w(p, r) - y
        starts = [[a, c1, 0.0] for a in (-1e-3, 0, 1e-3, 1e-2) for c1 in (0.05, 0.2, 0.5, 1.0)]
    else:
        fun = lambda p: continuum_w(p, r) - y
        starts = [[np.log(l), np.log(a)] for l in (0.5, 1, 3, 10, 30) for a in (0.05, 0.3, 1, 3)]
    best = None
    for s in starts:
        res = least_squares(fun, s, method="trf", x_scale="jac", xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=5000)
        rmse = np.sqrt(np.mean(res.fun**2))
        if best is None or rmse < best[0]:
            best = (rmse, res.x)
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--clem", default="target/release/clem")
    args = ap.parse_args()
    rng = np.random.default_rng(2026)
    r = np.linspace(0, R, 121)
    cases = [
        ("clem", "clem", clem_w([0.0008, 0.25, 0.0], r)),
        ("clem", "clem-steep", clem_w([0.002, 0.6, 0.0], r)),
        ("continuum", "continuum", continuum_w(np.log([3.0, 0.4]), r)),
        ("continuum", "continuum-wide", continuum_w(np.log([8.0, 1.5]), r)),
        # Each model fitted to the other's shape: the misfit, not the noise, dominates.
        ("clem", "clem-on-continuum", continuum_w(np.log([3.0, 0.4]), r)),
        ("continuum", "continuum-on-clem", clem_w([0.0008, 0.25, 0.0], r)),
    ]
    failed = 0
    with tempfile.TemporaryDirectory() as d:
        for model, name, w in cases:
            y = w + 0.01 * rng.standard_normal(r.size)
            path = Path(d) / f"{name}.csv"
            path.write_text("r_mm,displacement_mm\n" + "".join(f"{float(a)!r},{float(-3.0 * b)!r}\n" for a, b in zip(r, y)))
            out = subprocess.run([args.clem, "fit", "--profile", str(path), "--model", model, "--json"],
                                 capture_output=True, text=True)
            if out.returncode != 0:
                print(f"{name}: clem failed: {out.stderr.strip()}")
                failed += 1
                continue
            ours = json.loads(out.stdout)["models"][model]["rmse"]
            # clem normalises by the sample at r = 0; do the same here.
            theirs, x = best_scipy(model, r, y / y[0])
            ratio = ours / theirs
            ok = ratio <= 1.01
            failed += not ok
            print(f"{name:20} clem rmse {ours:.6f}  scipy rmse {theirs:.6f}  ratio {ratio:.4f}  {'ok' if ok else 'WORSE'}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
