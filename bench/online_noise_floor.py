#!/usr/bin/env python3
"""The noise floor of a camera-only On-Line HIPS fit on the paper study (standard library only).

Question: with 0.5 px detections, how well can *any* method place the tool if all it knows
about the target's neighbourhood is N detections of the fiducial taken at the target itself,
with no model error at all? That is the best a camera-only refit can do from its transition
samples: the preplan's 40 samples are 4.7 px (RMS) away from any single CAHVOR model, so a
camera-only fit has to weight them down near the target.

For each kept target T the final tool error is the triangulation of the error of the mean of
the N detections, e = (JᵀJ)⁻¹Jᵀ δ with J the 4 × 3 Jacobian of (u_L, v_L, u_R, v_R) at T
(the paper's truth cameras, independently written here from camera-models.md §4) and
δ ~ N(0, σ²/N). The script draws δ for every target, takes the per-seed mean and 3σ of |e|
over the targets as the study does, and averages over seeds.

Usage: python3 bench/online_noise_floor.py STUDY.json
STUDY.json is the `--json` of `hips sim-study --variant paper` (for the kept targets).
"""
import json
import math
import random
import sys


def sub(a, b):
    return [x - y for x, y in zip(a, b)]


def add(a, b):
    return [x + y for x, y in zip(a, b)]


def dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def scale(a, s):
    return [x * s for x in a]


def unit(a):
    return scale(a, 1.0 / math.sqrt(dot(a, a)))


# The paper's Table 1 camera (paper-study.md "The cameras"), C in metres.
C = [0.09147, -0.05154, 0.13049]
A = unit([0.932, 0.050, 0.359])
H = [265.423, 355.507, 110.901]
V = [36.251, 2.523, 367.422]
O = unit([0.920, 0.048, 0.388])
R = [0.0, -0.275, 0.0482]
H_PRIME = unit(sub(H, scale(A, dot(A, H))))


def cahvor(c):
    """CAHVOR projection of camera centre c (camera-models.md §4)."""

    def project(p_world):
        p = sub(p_world, c)
        omega = dot(p, O)
        lam = sub(p, scale(O, omega))
        tau = dot(lam, lam) / (omega * omega)
        mu = R[0] + R[1] * tau + R[2] * tau * tau
        q = add(p, scale(lam, mu))
        return [dot(q, H) / dot(q, A), dot(q, V) / dot(q, A)]

    return project


CAMERAS = [cahvor(C), cahvor(add(C, scale(H_PRIME, 0.10)))]
GRID = [
    [x, y, z]
    for z in (0.15, 0.30)
    for y in (-0.20, -0.10, 0.0, 0.10, 0.20)
    for x in (0.40, 0.46, 0.52, 0.58, 0.64, 0.70)
]


def stereo_jacobian(p):
    rows = []
    for f in CAMERAS:
        cols = []
        for i in range(3):
            d = [0.0, 0.0, 0.0]
            d[i] = 1e-6
            a, b = f(add(p, d)), f(sub(p, d))
            cols.append([(a[k] - b[k]) / 2e-6 for k in range(2)])
        rows += [[cols[i][k] for i in range(3)] for k in range(2)]
    return rows


def inv3(m):
    (a, b, c), (d, e, f), (g, h, i) = m
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return [
        [(e * i - f * h) / det, (c * h - b * i) / det, (b * f - c * e) / det],
        [(f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det],
        [(d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det],
    ]


def triangulation_maps(indices):
    """(JᵀJ)⁻¹Jᵀ (3 × 4, m per px) for each target."""
    out = []
    for k in indices:
        j = stereo_jacobian(GRID[k])
        jtj = [[sum(j[r][a] * j[r][b] for r in range(4)) for b in range(3)] for a in range(3)]
        ji = inv3(jtj)
        out.append([[sum(ji[a][b] * j[r][b] for b in range(3)) for r in range(4)] for a in range(3)])
    return out


def floor(maps, n_eff, sigma_px=0.5, seeds=2000):
    rnd = random.Random(1)
    s = sigma_px / math.sqrt(n_eff)
    means, sigma3 = [], []
    for _ in range(seeds):
        errs = []
        for m in maps:
            d = [rnd.gauss(0.0, s) for _ in range(4)]
            e = [sum(m[a][r] * d[r] for r in range(4)) for a in range(3)]
            errs.append(math.sqrt(dot(e, e)) * 1000.0)
        mean = sum(errs) / len(errs)
        means.append(mean)
        sigma3.append(3.0 * math.sqrt(sum((x - mean) ** 2 for x in errs) / len(errs)))
    return sum(means) / len(means), sum(sigma3) / len(sigma3)


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        doc = json.load(f)
    run = doc["runs"][0] if "runs" in doc else doc
    maps = triangulation_maps(run["target_grid_indices"])
    print(f"{len(maps)} targets, 0.5 px per detection, no model error")
    paper_n = (sum(range(1, 21)) ** 2) / sum(j * j for j in range(1, 21))
    for label, n in [
        ("20 samples weighted W_j = j (effective N)", paper_n),
        ("20 samples, equal weights", 20.0),
        ("30", 30.0),
        ("32", 32.0),
        ("40", 40.0),
        ("60 (every sample of the protocol)", 60.0),
    ]:
        mean, s3 = floor(maps, n)
        print(f"N = {n:5.1f} {label:42s} mean {mean:.3f} mm, 3σ {s3:.3f} mm")


if __name__ == "__main__":
    main()
