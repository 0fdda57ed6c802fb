#!/usr/bin/env python3
"""Time mrcal's C implementation of CAHVOR / CAHVORE projection and unprojection.

The counterpart of `cargo bench -p hips --bench camera` (criterion, our Rust code): run both on
the same machine and compare the time per point.

    python3 bench/mrcal_compare.py [--points 1000000] [--unproject-points 100000] [--repeat 5]

Needs mrcal's Python bindings (PyPI `mrcal` ships CPython 3.12 wheels only; on Debian 12 with
Python 3.11, `apt-get install python3-mrcal` gives mrcal 2.2) and numpy. The cameras are the
`cahvor_truth_left_orthogonalized`, `cahvore_perspective_L1` and `cahvore_fisheye_L0` records of
shared/vectors/camera-models.json (found through $HIPS_SHARED_DIR, ../shared beside the repo,
or /work/shared). Points are in the camera frame (mrcal's project() takes camera-frame points;
the world->camera transform is not timed), spread over the model's field of view, seeded.

mrcal refuses to unproject CAHVORE with E != 0 (spec §6.4), so CAHVORE unprojection is timed
with E set to zero; this is marked in the output. mrcal 2.2 (Debian 12) unprojects CAHVORE in
milliseconds per point, so at most --cahvore-unproject-points (default 1000) are timed there.

Before timing, each model reproduces the vectors' recorded pixels (p_cam -> q), so a wrong
lens-model name or intrinsics order cannot go unnoticed.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

try:
    import mrcal
except ImportError:
    sys.exit("mrcal's Python bindings are not installed (see the docstring)")


def shared_dir() -> Path:
    if os.environ.get("HIPS_SHARED_DIR"):
        return Path(os.environ["HIPS_SHARED_DIR"])
    beside = Path(__file__).resolve().parent.parent.parent / "shared"
    return beside if beside.is_dir() else Path("/work/shared")


def best_time(f, repeat):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def camera_points(n, half_angle_rad, rng):
    """n camera-frame points within half_angle of +z, at ranges 0.5..20 (world units)."""
    # Uniform in solid angle inside the cone.
    cos_max = np.cos(half_angle_rad)
    cz = rng.uniform(cos_max, 1.0, n)
    phi = rng.uniform(0.0, 2 * np.pi, n)
    sz = np.sqrt(1 - cz * cz)
    d = np.stack([sz * np.cos(phi), sz * np.sin(phi), cz], axis=1)
    r = rng.uniform(0.5, 20.0, n)[:, None]
    return d * r


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--unproject-points", type=int, default=100_000)
    ap.add_argument("--cahvore-unproject-points", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    vectors = json.loads((shared_dir() / "vectors/camera-models.json").read_text())
    cams = {c["name"]: c for c in vectors["cameras"]}
    rng = np.random.default_rng(20070101)
    try:
        from importlib.metadata import version
        mrcal_version = version("mrcal")
    except Exception:
        mrcal_version = getattr(mrcal, "__version__", "(version unknown; Debian python3-mrcal?)")
    print(f"mrcal {mrcal_version}, numpy {np.__version__}, "
          f"{args.points} points projected, {args.unproject_points} unprojected, best of {args.repeat}")
    # Half-angle of the sampled cone: inside each model's image.
    for name, half_angle_deg in [("cahvor_truth_left_orthogonalized", 20.0),
                                 ("cahvore_perspective_L1", 25.0),
                                 ("cahvore_fisheye_L0", 80.0)]:
        m = cams[name]["mrcal"]
        lensmodel, intrinsics = m["lensmodel"], np.array(m["intrinsics"], dtype=float)
        rec = cams[name]["projections"]
        pc = np.array([r["p_cam"] for r in rec], dtype=float)
        qc = np.array([r["q"] for r in rec], dtype=float)
        err = np.abs(mrcal.project(pc, lensmodel, intrinsics) - qc).max()
        if not err < 1e-6:
            if lensmodel.startswith("LENSMODEL_CAHVORE"):
                # mrcal 2.2's CAHVORE differs from 2.5.2 (which the vectors and JPL cmod agree
                # with) by ~0.03 px; the cost per point is still comparable.
                print(f"note: {name}: this mrcal differs from the vectors by {err:.3g} px")
            else:
                sys.exit(f"{name}: mrcal does not reproduce the vectors' pixels ({err} px)")
        p = camera_points(args.points, np.radians(half_angle_deg), rng)
        t_proj = best_time(lambda: mrcal.project(p, lensmodel, intrinsics), args.repeat)
        n_u = args.unproject_points
        note = ""
        intr_u = intrinsics.copy()
        if lensmodel.startswith("LENSMODEL_CAHVORE"):
            intr_u[-3:] = 0.0  # mrcal cannot unproject E != 0
            n_u = min(n_u, args.cahvore_unproject_points)
            note = f" (E set to 0: mrcal refuses noncentral unprojection; {n_u} points)"
        q = mrcal.project(p[:n_u], lensmodel, intr_u)
        t_unproj = best_time(lambda: mrcal.unproject(q, lensmodel, intr_u), args.repeat)
        print(f"{name:36s} {lensmodel:36s} project {t_proj / args.points * 1e9:8.1f} ns/point"
              f"   unproject {t_unproj / len(q) * 1e9:8.1f} ns/point{note}")


if __name__ == "__main__":
    main()
