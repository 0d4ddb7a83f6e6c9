#!/usr/bin/env python3
"""clem's marching cubes against scikit-image's `measure.marching_cubes`, side by side.

Runs both on the same volume and level and compares vertex count, face count (within 1 %)
and area (within 0.5 %), and times both (best of --repeat runs each, marching cubes only).
Volumes: a synthetic sphere (analytic distance field) and, when present, the POPI thorax DICOM
series at level -300 HU, where clem must also be at least 3x faster.

    pip install numpy scikit-image pydicom
    python3 scripts/mc_vs_skimage.py [--ct DIR] [--level HU] [--repeat N] [--no-build]

scikit-image is called with allow_degenerate=False, the output clem produces (clem drops
zero-area triangles and merges their coincident corners); the time of scikit-image's default
(allow_degenerate=True, which skips that clean-up) is printed too and is the one the speed
criterion uses. Exits non-zero when a criterion fails.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from skimage import measure

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_CT = os.path.join(ROOT, "..", "shared", "data", "ct", "popi-thorax-00")
EXAMPLE = os.path.join(ROOT, "target", "release", "examples", "mc_raw")


def load_dicom_series(folder):
    """HU volume shaped (nz, ny, nx) and spacing (sx, sy, sz) in mm, slices sorted along z."""
    import pydicom

    slices = []
    for name in sorted(os.listdir(folder)):
        path = os.path.join(folder, name)
        try:
            ds = pydicom.dcmread(path)
        except Exception:  # not DICOM
            continue
        if "PixelData" in ds:
            slices.append(ds)
    if len(slices) < 2:
        raise SystemExit(f"{folder}: fewer than two DICOM slices")
    slices.sort(key=lambda ds: float(ds.ImagePositionPatient[2]))
    vol = np.stack(
        [
            ds.pixel_array.astype(np.float32) * float(getattr(ds, "RescaleSlope", 1))
            + float(getattr(ds, "RescaleIntercept", 0))
            for ds in slices
        ]
    )
    z = [float(ds.ImagePositionPatient[2]) for ds in slices]
    dz = float(np.median(np.diff(z)))
    sy, sx = (float(v) for v in slices[0].PixelSpacing)  # row spacing, column spacing
    return vol, (sx, sy, dz)


def sphere_volume(n=96, radius=30.0, spacing=(1.0, 1.0, 1.0)):
    """Signed field radius - distance from the centre (inside positive), shaped (nz, ny, nx)."""
    c = [(n - 1) * s / 2 for s in spacing]
    z, y, x = np.meshgrid(
        *[np.arange(n) * spacing[a] - c[a] for a in (2, 1, 0)], indexing="ij"
    )
    return (radius - np.sqrt(x * x + y * y + z * z)).astype(np.float32)


def run_clem(vol, spacing, level, repeat):
    nz, ny, nx = vol.shape
    with tempfile.TemporaryDirectory() as tmp:
        raw = os.path.join(tmp, "vol.raw")
        np.ascontiguousarray(vol, dtype="<f4").tofile(raw)
        env = dict(os.environ, CLEM_MC_REPEAT=str(repeat))
        out = subprocess.run(
            [EXAMPLE, raw, str(nx), str(ny), str(nz), *map(str, spacing), str(level)],
            check=True,
            capture_output=True,
            text=True,
            env=env,
        )
    return json.loads(out.stdout)


def run_skimage(vol, spacing, level, repeat, allow_degenerate):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        verts, faces, _, _ = measure.marching_cubes(
            vol,
            level=level,
            spacing=spacing[::-1],  # skimage works in (z, y, x)
            allow_degenerate=allow_degenerate,
        )
        best = min(best, time.perf_counter() - t0)
    area = measure.mesh_surface_area(verts, faces)
    return {"vertices": len(verts), "faces": len(faces), "area_mm2": area, "seconds": best}


def noise_volume(n=64, seed=1):
    """Uniform noise in (-0.5, 0.5) inside an outside border: every ambiguous case occurs."""
    rng = np.random.default_rng(seed)
    vol = (rng.random((n, n, n)) - 0.5).astype(np.float32)
    vol[0, :, :] = vol[-1, :, :] = vol[:, 0, :] = vol[:, -1, :] = vol[:, :, 0] = vol[:, :, -1] = -1
    return vol


def compare(name, vol, spacing, level, repeat, need_speedup, informational=False):
    clem = run_clem(vol, spacing, level, repeat)
    sk = run_skimage(vol, spacing, level, repeat, allow_degenerate=False)
    sk_default = run_skimage(vol, spacing, level, repeat, allow_degenerate=True)
    rel = lambda a, b: abs(a - b) / b
    dv = rel(clem["vertices"], sk["vertices"])
    df = rel(clem["faces"], sk["faces"])
    da = rel(clem["area_mm2"], sk["area_mm2"])
    speedup = sk_default["seconds"] / clem["seconds"]
    print(f"\n== {name}: shape (nz, ny, nx) {vol.shape}, spacing {spacing} mm, level {level}")
    print(f"{'':22}{'vertices':>12}{'faces':>12}{'area mm2':>16}{'seconds':>10}")
    for label, r in [
        ("clem", clem),
        ("skimage (no degen.)", sk),
        ("skimage (default)", sk_default),
    ]:
        print(
            f"{label:22}{r['vertices']:>12}{r['faces']:>12}{r['area_mm2']:>16.1f}{r['seconds']:>10.3f}"
        )
    print(
        f"relative difference: vertices {dv:.3%}, faces {df:.3%}, area {da:.3%}; "
        f"speed-up vs skimage default {speedup:.2f}x "
        f"(vs no-degenerate {sk['seconds'] / clem['seconds']:.2f}x), clem threads {clem.get('threads')}"
    )
    if "signed_volume_mm3" in clem:
        print(f"clem signed volume {clem['signed_volume_mm3']:.1f} mm3 (positive: outward normals)")
    if informational:
        print("(informational: not a criterion)")
        return []
    failures = []
    if dv > 0.01:
        failures.append(f"{name}: vertex count differs by {dv:.3%} (> 1 %)")
    if df > 0.01:
        failures.append(f"{name}: face count differs by {df:.3%} (> 1 %)")
    if da > 0.005:
        failures.append(f"{name}: area differs by {da:.3%} (> 0.5 %)")
    if clem.get("signed_volume_mm3", 1.0) <= 0:
        failures.append(f"{name}: clem's signed volume is not positive")
    if need_speedup and speedup < 3.0:
        failures.append(f"{name}: clem is only {speedup:.2f}x faster than scikit-image (< 3x)")
    return failures


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ct", default=DEFAULT_CT, help="DICOM series folder (POPI thorax)")
    ap.add_argument("--level", type=float, default=-300.0, help="iso level in HU for the CT")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per method (best kept)")
    ap.add_argument("--no-build", action="store_true", help="do not run cargo build first")
    args = ap.parse_args()

    if not args.no_build:
        subprocess.run(
            ["cargo", "build", "--release", "-q", "-p", "clem-anatomy", "--example", "mc_raw"],
            check=True,
            cwd=ROOT,
        )
    failures = []
    failures += compare("sphere r=30 mm", sphere_volume(), (1.0, 1.0, 1.0), 0.0, args.repeat, False)
    failures += compare(
        "sphere r=30 mm, anisotropic",
        sphere_volume(n=120, spacing=(0.7, 0.8, 1.5)),
        (0.7, 0.8, 1.5),
        0.0,
        args.repeat,
        False,
    )
    # Pure noise exercises every ambiguous configuration; clem resolves face ambiguities like
    # scikit-image (asymptotic decider) but never opens a tunnel through a cell interior, so
    # counts may differ here more than on real surfaces.
    failures += compare(
        "noise 64^3", noise_volume(), (1.0, 1.0, 1.0), 0.0, args.repeat, False, informational=True
    )
    if os.path.isdir(args.ct):
        vol, spacing = load_dicom_series(args.ct)
        print(f"\nloaded {args.ct}: {vol.shape[::-1]} (nx, ny, nz), spacing {spacing}, "
              f"HU [{vol.min():.0f}, {vol.max():.0f}]")
        failures += compare(
            f"CT at {args.level:g} HU", vol, spacing, args.level, args.repeat, True
        )
    else:
        print(f"\nskipping the CT comparison: {args.ct} is not a folder")
    if failures:
        print("\nFAILED:\n  " + "\n  ".join(failures))
        sys.exit(1)
    print("\nall criteria met")


if __name__ == "__main__":
    main()
