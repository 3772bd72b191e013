#!/usr/bin/env python3
"""Write a synthetic campaign CSV (DATA.md format) computed with identify_scipy's models.

    python3 tests/reference/make_synthetic.py --model hybrid --poses 15 out.csv
        [--cycles C] [--noise-mm S] [--seed K] [--no-reference]

Joint readings are drawn uniformly from phi0 in [-45, 45], phi1 in [65, 145], phi4 in
[-15, 40] deg (seeded); positions are the model's points for the test-vector deviations of
KINEMATICS.md, written with full double precision (repr) so that noise-free data are exact. The five
EN ISO 9283 reference points (nominal IK) are appended with role=reference unless
--no-reference is given; the identification must ignore them.
"""

import argparse
import csv
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import identify_scipy as ref  # noqa: E402

REFERENCE_POINTS = [(500, 0, 506), (700, -320, 366), (700, 320, 366), (300, 320, 600), (300, -320, 600)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", choices=sorted(ref.MODELS), default="hybrid")
    ap.add_argument("--poses", type=int, default=15)
    ap.add_argument("--cycles", type=int, default=1)
    ap.add_argument("--noise-mm", type=float, default=0.0, help="std dev of Gaussian noise per coordinate")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("out")
    a = ap.parse_args()

    params, fk = ref.MODELS[a.model]
    x = ref.to_internal([ref.TEST_DEV[n] for n, _ in params], params)
    rng = np.random.default_rng(a.seed)
    lo, hi = np.array([-45.0, 65.0, -15.0]), np.array([45.0, 145.0, 40.0])
    phis = lo + (hi - lo) * rng.random((a.poses, 3))

    rows = []
    for i, p in enumerate(phis, 1):
        r = fk(x, p[None, :] * ref.DEG)[0] / ref.MM
        for c in range(1, a.cycles + 1):
            m = r + rng.normal(0.0, a.noise_mm, 3) if a.noise_mm > 0 else r
            rows.append(["1", f"P{i:02d}", c, "identification", *p, *m, 10.0 * len(rows)])
    if not a.no_reference:
        for k, pt in enumerate(REFERENCE_POINTS, 1):
            p = np.array(ref.nominal_ik(pt))
            r = fk(x, p[None, :] * ref.DEG)[0] / ref.MM
            rows.append(["1", f"R{k}", 1, "reference", *p, *r, 10.0 * len(rows)])

    with open(a.out, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["arm", "pose", "cycle", "role", "phi0_deg", "phi1_deg", "phi4_deg",
                    "x_mm", "y_mm", "z_mm", "t_s"])
        for row in rows:
            w.writerow(row[:4] + [repr(float(v)) for v in row[4:10]] + [f"{row[10]:.1f}"])


if __name__ == "__main__":
    main()
