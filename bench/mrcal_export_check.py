#!/usr/bin/env python3
"""mrcal reads `hips model export --format mrcal` files and projects like `hips model project`.

    apt-get install -y python3-mrcal           # Debian 12: mrcal 2.2, system python
    cargo build -p hips-bin
    /usr/bin/python3 bench/mrcal_export_check.py [--hips target/debug/hips]

For every skew-free camera of shared/vectors/camera-models.json (found through
$HIPS_SHARED_DIR, ../shared beside the repo, or /work/shared): its JPL file (the vectors'
`cahvor_file_written_by_mrcal`) is exported by hips to a .cameramodel, loaded with
`mrcal.cameramodel`, and the vectors' world points are projected by mrcal (through the file's
extrinsics) and by `hips model project` on the JPL file. Printed per camera: the largest
difference (px) between the two, and, as a control, between mrcal on hips's file and mrcal on
the vectors' own mrcal-written .cameramodel. Exits non-zero when a CAHVOR camera differs by
more than 1e-6 px. (mrcal 2.2's CAHVORE differs from mrcal 2.5.2 / JPL cmod / hips, see
bench/README.md; the control shows whether a CAHVORE difference is the file's or mrcal's.)
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

try:
    import mrcal
except ImportError:
    sys.exit("mrcal's Python bindings are not installed (apt-get install python3-mrcal)")


def shared_dir() -> Path:
    if os.environ.get("HIPS_SHARED_DIR"):
        return Path(os.environ["HIPS_SHARED_DIR"])
    beside = Path(__file__).resolve().parent.parent.parent / "shared"
    return beside if beside.is_dir() else Path("/work/shared")


def mrcal_project(model, points):
    rt = model.extrinsics_rt_fromref()
    p_cam = mrcal.transform_point_rt(rt, points)
    lens, intr = model.intrinsics()
    return mrcal.project(p_cam, lens, intr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hips", default="target/debug/hips")
    args = ap.parse_args()
    vectors = json.loads((shared_dir() / "vectors/camera-models.json").read_text())
    worst_cahvor = 0.0
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for cam in vectors["cameras"]:
            if "mrcal" not in cam:
                continue  # the skewed camera: mrcal cannot hold it (export refuses it)
            name = cam["name"]
            lens = cam["mrcal"]["lensmodel"]
            ext = "cahvore" if "CAHVORE" in lens else "cahvor"
            jpl = Path(tmp) / f"{name}.{ext}"
            jpl.write_text(cam["cahvor_file_written_by_mrcal"])
            out = Path(tmp) / f"{name}.cameramodel"
            subprocess.run([args.hips, "model", "export", "--format", "mrcal", str(jpl),
                            "--out", str(out)], check=True)
            ours = mrcal.cameramodel(str(out))
            ref_file = Path(tmp) / f"{name}.ref.cameramodel"
            ref_file.write_text(cam["mrcal_cameramodel_file"])
            ref = mrcal.cameramodel(str(ref_file))
            pts = np.array([p["P_world"] for p in cam["projections"]])
            stdin = "\n".join(",".join(repr(x) for x in p) for p in pts) + "\n"
            res = subprocess.run([args.hips, "model", "project", str(jpl)], input=stdin,
                                 capture_output=True, text=True, check=True)
            hips_q, keep = [], []
            for i, line in enumerate(res.stdout.split("\n")[: len(pts)]):
                if line.strip() != "none":
                    hips_q.append([float(x) for x in line.split(",")])
                    keep.append(i)
            hips_q = np.array(hips_q)
            q_ours = mrcal_project(ours, pts[keep])
            q_ref = mrcal_project(ref, pts[keep])
            finite = np.all(np.isfinite(q_ours), axis=1)
            d_hips = np.linalg.norm(q_ours[finite] - hips_q[finite], axis=1).max()
            d_ref = np.linalg.norm(q_ours[finite] - q_ref[finite], axis=1).max()
            rows.append((name, ours.intrinsics()[0], len(keep), d_hips, d_ref))
            if "CAHVORE" not in lens:
                worst_cahvor = max(worst_cahvor, d_hips)
    try:
        from importlib.metadata import version
        v = version("mrcal")
    except Exception:
        try:
            v = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", "python3-mrcal"],
                               capture_output=True, text=True).stdout or "?"
        except OSError:
            v = "?"
        v = getattr(mrcal, "__version__", v)
    print(f"mrcal {v}")
    print(f"{'camera':40s} {'lensmodel':34s} {'points':>6s} {'|mrcal - hips| px':>18s} "
          f"{'|ours - vectors file| px':>24s}")
    for name, lens, n, d_hips, d_ref in rows:
        print(f"{name:40s} {lens:34s} {n:6d} {d_hips:18.3e} {d_ref:24.3e}")
    if worst_cahvor > 1e-6:
        sys.exit(f"CAHVOR: mrcal and hips differ by {worst_cahvor:.3e} px > 1e-6")


if __name__ == "__main__":
    main()
