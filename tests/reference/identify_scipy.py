#!/usr/bin/env python3
"""Reference identification of the PARAGRIP arm parameters with SciPy.

Independent re-implementation of the serial (11 parameter) and hybrid (14 parameter)
kinematic models of /work/shared/spec/KINEMATICS.md, used to cross-check (values and
timing) the Rust implementation of Paracal.

    python3 tests/reference/identify_scipy.py --model hybrid|serial campaign.csv \
        [--repeat N] [--json] [--jac analytic|2-point] [--arm LABEL]

* Reads a campaign CSV in the format of /work/shared/spec/DATA.md (columns by name), keeps
  only rows with role == identification; every row (every cycle) is one observation.
* Identifies the deviations with scipy.optimize.least_squares(method='lm'), starting from
  zero deviations. Internally angles are in rad and lengths in m (the thesis' 1 m
  characteristic length, sec. 4.5), residuals are the position errors in m
  (3 per observation: model - measured).
* Default Jacobian: analytic (closed form; the hybrid phi2 derivatives come from the implicit
  function theorem on the loop closure). `--jac 2-point` uses SciPy/MINPACK forward
  differences instead.
* Before anything else the script checks itself against the test vectors of KINEMATICS.md
  (positions to 1e-6 mm, hybrid phi2 to 1e-6 deg, nominal IK) and the analytic Jacobian
  against central differences; it aborts if any check fails.
"""

import argparse
import csv
import json
import math
import os
import platform
import statistics
import sys
import time

import numpy as np
import scipy
from scipy.optimize import least_squares

# --------------------------------------------------------------------------------------
# Nominal geometry (KINEMATICS.md), metres
# --------------------------------------------------------------------------------------
L1_NOM = 0.350
L2_NOM = 0.150
L3_NOM = 0.350
L4_NOM = 0.150
LK_NOM = 0.6293

DEG = math.pi / 180.0
MM = 1e-3

# Parameter order and interface units exactly as in KINEMATICS.md.
SERIAL_PARAMS = [
    ("dphi0", "deg"), ("dphi1", "deg"), ("dphi4", "deg"),
    ("dl1", "mm"), ("dlk", "mm"),
    ("dx", "mm"), ("dy", "mm"), ("dz", "mm"), ("dytcp", "mm"),
    ("dalpha", "deg"), ("dbeta", "deg"),
]
HYBRID_PARAMS = [
    ("dphi0", "deg"), ("dphi1", "deg"), ("dphi4", "deg"),
    ("dl1", "mm"), ("dl2", "mm"), ("dl3", "mm"), ("dlk", "mm"),
    ("dx", "mm"), ("dy", "mm"), ("dz", "mm"), ("dytcp", "mm"),
    ("dalpha", "deg"), ("dbeta", "deg"),
    ("dxaxis", "mm"),
]


def to_internal(values, params):
    """Interface units (deg, mm) -> internal (rad, m)."""
    return np.array([v * (DEG if u == "deg" else MM) for v, (_, u) in zip(values, params)])


def to_interface(x, params):
    """Internal (rad, m) -> interface units (deg, mm)."""
    return [float(v) / (DEG if u == "deg" else MM) for v, (_, u) in zip(x, params)]


# --------------------------------------------------------------------------------------
# Rotations
# --------------------------------------------------------------------------------------
def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def drot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[0.0, 0.0, 0.0], [0.0, -s, -c], [0.0, c, -s]])


def drot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[-s, 0.0, c], [0.0, 0.0, 0.0], [-c, 0.0, -s]])


def _place(q0, v, dv, alpha, beta, t, want_jac):
    """r = Rx(beta) Ry(alpha) Rz(q0) v + t for arrays of poses.

    q0: (N,), v: (N,3), dv: list of (N,3) derivatives of v w.r.t. the in-plane parameters.
    Returns r (N,3) and, if want_jac, a dict with the columns (N,3) for q0, each dv,
    alpha and beta (translation columns are the unit vectors and added by the caller).
    """
    c0, s0 = np.cos(q0), np.sin(q0)

    def rz(w):
        return np.stack((c0 * w[:, 0] - s0 * w[:, 1], s0 * w[:, 0] + c0 * w[:, 1], w[:, 2]), axis=1)

    u = rz(v)
    rxb, ryb = rot_x(beta), rot_y(alpha)
    R = rxb @ ryb
    r = u @ R.T + t
    if not want_jac:
        return r, None
    dq0 = np.stack((-s0 * v[:, 0] - c0 * v[:, 1], c0 * v[:, 0] - s0 * v[:, 1], np.zeros_like(q0)), axis=1) @ R.T
    cols = {
        "q0": dq0,
        "v": [rz(d) @ R.T for d in dv],
        "alpha": u @ (rxb @ drot_y(alpha)).T,
        "beta": u @ (drot_x(beta) @ ryb).T,
    }
    return r, cols


# --------------------------------------------------------------------------------------
# Serial model (thesis eq. 4.5, 4.6)
# --------------------------------------------------------------------------------------
def serial_fk(x, phi, want_jac=False):
    """x: internal parameters (11,), phi: (N,3) joint readings in rad -> r (N,3) in m."""
    dphi0, dphi1, dphi4, dl1, dlk, dx, dy, dz, dytcp, dalpha, dbeta = x
    q0 = phi[:, 0] + dphi0
    q1 = phi[:, 1] + dphi1
    q4 = phi[:, 2] + dphi4
    L1, Lk = L1_NOM + dl1, LK_NOM + dlk
    c1, s1, c4, s4 = np.cos(q1), np.sin(q1), np.cos(q4), np.sin(q4)
    z = np.zeros_like(q1)
    v = np.stack((L1 * c1 + Lk * c4, np.full_like(q1, dytcp), L1 * s1 + Lk * s4), axis=1)
    dv = [
        np.stack((-L1 * s1, z, L1 * c1), axis=1),  # dphi1
        np.stack((-Lk * s4, z, Lk * c4), axis=1),  # dphi4
        np.stack((c1, z, s1), axis=1),             # dl1
        np.stack((c4, z, s4), axis=1),             # dlk
        np.stack((z, z + 1.0, z), axis=1),         # dytcp
    ]
    r, cols = _place(q0, v, dv, dalpha, dbeta, np.array([dx, dy, dz]), want_jac)
    if not want_jac:
        return r
    n = phi.shape[0]
    J = np.empty((n, 3, 11))
    J[:, :, 0] = cols["q0"]
    J[:, :, 1], J[:, :, 2], J[:, :, 3], J[:, :, 4], J[:, :, 8] = cols["v"]
    J[:, :, 5:8] = np.eye(3)
    J[:, :, 9] = cols["alpha"]
    J[:, :, 10] = cols["beta"]
    return r, J


# --------------------------------------------------------------------------------------
# Hybrid model (thesis eq. 4.35, 4.38, Annex 9.1)
# --------------------------------------------------------------------------------------
def closure_phi2(L1, L2, L3, l4, q1, q4):
    """phi2 of the parallelogram loop, branch nearest q4, returned as q4 + wrapped offset."""
    A = 2.0 * L2 * (L1 * np.cos(q1) - l4 * np.cos(q4))
    B = 2.0 * L2 * (L1 * np.sin(q1) - l4 * np.sin(q4))
    C = L3 * L3 - L1 * L1 - L2 * L2 - l4 * l4 + 2.0 * L1 * l4 * np.cos(q1 - q4)
    base = np.arctan2(B, A)
    # Clipping only matters for a loop that cannot close (never near the nominal geometry).
    d = np.arccos(np.clip(C / np.hypot(A, B), -1.0, 1.0))

    def off(a):  # a - q4 wrapped to (-pi, pi]
        return np.angle(np.exp(1j * (a - q4)))

    o1, o2 = off(base + d), off(base - d)
    return q4 + np.where(np.abs(o1) <= np.abs(o2), o1, o2)


def hybrid_fk(x, phi, want_jac=False, return_phi2=False):
    """x: internal parameters (14,), phi: (N,3) joint readings in rad -> r (N,3) in m."""
    (dphi0, dphi1, dphi4, dl1, dl2, dl3, dlk, dx, dy, dz, dytcp, dalpha, dbeta, dxaxis) = x
    q0 = phi[:, 0] + dphi0
    q1 = phi[:, 1] + dphi1
    q4 = phi[:, 2] + dphi4
    L1, L2, L3, Lk, l4 = L1_NOM + dl1, L2_NOM + dl2, L3_NOM + dl3, LK_NOM + dlk, L4_NOM
    p2 = closure_phi2(L1, L2, L3, l4, q1, q4)
    c1, s1, c2, s2 = np.cos(q1), np.sin(q1), np.cos(p2), np.sin(p2)
    z = np.zeros_like(q1)
    v = np.stack((L1 * c1 + Lk * c2 + dxaxis, np.full_like(q1, dytcp), L1 * s1 + Lk * s2), axis=1)
    dv = []
    if want_jac:
        # Implicit derivatives of phi2 from F = |w|^2 - L3^2 = 0,
        # w = L1 e(q1) + L2 e(phi2) - l4 e(q4) (= L3 e(phi3)); dphi2/dp = -F_p / F_phi2.
        c4, s4 = np.cos(q4), np.sin(q4)
        wx = L1 * c1 + L2 * c2 - l4 * c4
        wy = L1 * s1 + L2 * s2 - l4 * s4
        f_p2 = L2 * (-wx * s2 + wy * c2)
        d_q1 = -(L1 * (-wx * s1 + wy * c1)) / f_p2
        d_q4 = -(-l4 * (-wx * s4 + wy * c4)) / f_p2
        d_L1 = -(wx * c1 + wy * s1) / f_p2
        d_L2 = -(wx * c2 + wy * s2) / f_p2
        d_L3 = -(-L3) / f_p2
        t2 = np.stack((-Lk * s2, z, Lk * c2), axis=1)  # dv/dphi2
        dv = [
            np.stack((-L1 * s1, z, L1 * c1), axis=1) + t2 * d_q1[:, None],  # dphi1
            t2 * d_q4[:, None],                                            # dphi4
            np.stack((c1, z, s1), axis=1) + t2 * d_L1[:, None],            # dl1
            t2 * d_L2[:, None],                                            # dl2
            t2 * d_L3[:, None],                                            # dl3
            np.stack((c2, z, s2), axis=1),                                 # dlk
            np.stack((z, z + 1.0, z), axis=1),                             # dytcp
            np.stack((z + 1.0, z, z), axis=1),                             # dxaxis
        ]
    r, cols = _place(q0, v, dv, dalpha, dbeta, np.array([dx, dy, dz]), want_jac)
    out = [r]
    if want_jac:
        n = phi.shape[0]
        J = np.empty((n, 3, 14))
        J[:, :, 0] = cols["q0"]
        for k, col in zip((1, 2, 3, 4, 5, 6, 10, 13), cols["v"]):
            J[:, :, k] = col
        J[:, :, 7:10] = np.eye(3)
        J[:, :, 11] = cols["alpha"]
        J[:, :, 12] = cols["beta"]
        out.append(J)
    if return_phi2:
        out.append(p2)
    return out[0] if len(out) == 1 else tuple(out)


MODELS = {
    "serial": (SERIAL_PARAMS, serial_fk),
    "hybrid": (HYBRID_PARAMS, hybrid_fk),
}


def nominal_ik(p_mm):
    """Nominal inverse kinematics, KINEMATICS.md: branch with phi1 > phi4. Returns degrees."""
    x, y, zz = (c * MM for c in p_mm)
    phi0 = math.atan2(y, x)
    rho = math.hypot(x, y)
    dist2 = rho * rho + zz * zz
    cg = (dist2 - L1_NOM ** 2 - LK_NOM ** 2) / (2.0 * L1_NOM * LK_NOM)
    gamma = math.acos(cg)  # phi1 - phi4 > 0
    phi4 = math.atan2(zz, rho) - math.atan2(L1_NOM * math.sin(gamma), LK_NOM + L1_NOM * math.cos(gamma))
    return phi0 / DEG, (phi4 + gamma) / DEG, phi4 / DEG


# --------------------------------------------------------------------------------------
# Self-check against the spec's test vectors
# --------------------------------------------------------------------------------------
TEST_DEV = {
    "dphi0": 0.1, "dphi1": -0.2, "dphi4": 0.15, "dl1": 0.3, "dl2": -0.4, "dl3": 0.5,
    "dlk": -0.6, "dx": 0.7, "dy": -0.8, "dz": 0.9, "dytcp": -1.0, "dalpha": 0.05,
    "dbeta": -0.07, "dxaxis": 0.2,
}
# (phi0, phi1, phi4) deg, serial r (mm), hybrid r (mm), hybrid phi2 (deg)
TEST_VECTORS = [
    ((0, 90, 0), (630.928296, -0.271272, 352.293569), (631.126238, -0.269889, 353.143221), 0.227448),
    ((35, 45, 3.1), (718.426133, 502.575018, 282.135114), (718.439127, 502.586073, 285.296229), 3.538593),
    ((-15, 146, 26.51), (263.843920, -71.155810, 479.749338), (264.026677, -71.204407, 479.770954), 26.662215),
    ((24.567, 66.052, 4.204), (701.348274, 320.173737, 367.272680), (701.400220, 320.199122, 369.135558), 4.524289),
    ((-46.848, 111.417, 25.828), (300.894679, -320.059860, 602.971134), (300.737151, -319.890516, 603.853902), 26.067533),
]


def self_check():
    tol = 1e-6  # mm (and deg for phi2); the table is rounded to 5e-7
    phi = np.array([tv[0] for tv in TEST_VECTORS], dtype=float) * DEG
    xs = to_internal([TEST_DEV[n] for n, _ in SERIAL_PARAMS], SERIAL_PARAMS)
    xh = to_internal([TEST_DEV[n] for n, _ in HYBRID_PARAMS], HYBRID_PARAMS)
    rs = serial_fk(xs, phi) / MM
    rh, p2 = hybrid_fk(xh, phi, return_phi2=True)
    rh = rh / MM
    p2 = p2 / DEG
    for i, (ang, r_ser, r_hyb, phi2) in enumerate(TEST_VECTORS):
        e_s = np.max(np.abs(rs[i] - np.array(r_ser)))
        e_h = np.max(np.abs(rh[i] - np.array(r_hyb)))
        e_p = abs(p2[i] - phi2)
        assert e_s <= tol, f"serial test vector {ang}: got {rs[i]}, want {r_ser} (err {e_s:.3g} mm)"
        assert e_h <= tol, f"hybrid test vector {ang}: got {rh[i]}, want {r_hyb} (err {e_h:.3g} mm)"
        assert e_p <= tol, f"hybrid phi2 {ang}: got {p2[i]:.9f}, want {phi2} (err {e_p:.3g} deg)"
    # zero deviations: both models give the same point
    r0s = serial_fk(np.zeros(11), phi)
    r0h = hybrid_fk(np.zeros(14), phi)
    assert np.max(np.abs(r0s - r0h)) / MM <= 1e-9, "serial and hybrid differ at zero deviations"
    # nominal IK of reference point (500, 0, 506)
    ik = nominal_ik((500.0, 0.0, 506.0))
    for got, want in zip(ik, (0.0, 107.505466, 15.881689)):
        assert abs(got - want) <= 1e-6, f"nominal IK: got {ik}, want (0, 107.505466, 15.881689)"
    back = serial_fk(np.zeros(11), np.array([ik]) * DEG)[0] / MM
    assert np.max(np.abs(back - np.array([500.0, 0.0, 506.0]))) <= 1e-9, "nominal IK round trip"
    # analytic Jacobians against central differences (at the test deviations)
    for fk, x in ((serial_fk, xs), (hybrid_fk, xh)):
        _, J = fk(x, phi, want_jac=True)
        h = 1e-7
        for k in range(x.size):
            xp, xm = x.copy(), x.copy()
            xp[k] += h
            xm[k] -= h
            num = (fk(xp, phi) - fk(xm, phi)) / (2 * h)
            err = np.max(np.abs(num - J[:, :, k]))
            assert err <= 1e-6 * max(1.0, np.max(np.abs(num))), f"{fk.__name__} Jacobian column {k}: err {err:.3g}"


# --------------------------------------------------------------------------------------
# Campaign CSV (DATA.md, arm measurements)
# --------------------------------------------------------------------------------------
class CampaignError(Exception):
    pass


REQUIRED = ["arm", "pose", "role", "phi0_deg", "phi1_deg", "phi4_deg", "x_mm", "y_mm", "z_mm"]
NUMERIC_OPTIONAL = ["t_s", "payload_kg", "temp_c"]
ANGLES = ["phi0_deg", "phi1_deg", "phi4_deg"]
POSITIONS = ["x_mm", "y_mm", "z_mm"]
DIRS = ["dir_phi0", "dir_phi1", "dir_phi4"]
ROLES = {"identification", "reference"}


def read_campaign(path):
    """Returns a list of dicts (all rows, validated) in file order. Raises CampaignError."""
    try:
        # utf-8-sig: accept a BOM; newline='': csv handles CRLF and quoted fields.
        with open(path, newline="", encoding="utf-8-sig") as fh:
            text = fh.read()
    except OSError as exc:
        raise CampaignError(f"{path}: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise CampaignError(f"{path}: not UTF-8 text ({exc})") from exc
    if not text.strip():
        raise CampaignError(f"{path}: empty file")
    reader = csv.reader(text.splitlines(keepends=True))
    try:
        header = next(reader)
    except StopIteration:
        raise CampaignError(f"{path}: empty file")
    header = [h.strip() for h in header]
    col = {}
    for j, name in enumerate(header, 1):
        if name in col:
            raise CampaignError(f"{path}:1: column {j}: duplicate column name {name!r}")
        col[name] = j - 1
    missing = [c for c in REQUIRED if c not in col]
    if missing:
        hint = ""
        if len(header) == 1 and any(d in header[0] for d in ";\t|"):
            hint = " (wrong delimiter? the file must be comma separated)"
        raise CampaignError(f"{path}:1: missing required column(s) {', '.join(missing)}{hint}")

    rows, seen = [], {}
    for fields in reader:
        line = reader.line_num
        if not fields or all(not f.strip() for f in fields):
            continue  # blank line
        if len(fields) != len(header):
            raise CampaignError(f"{path}:{line}: {len(fields)} fields, header has {len(header)}")
        rec = {name: fields[j].strip() for name, j in col.items()}

        def num(name):
            s = rec[name]
            try:
                v = float(s)
            except ValueError:
                raise CampaignError(f"{path}:{line}: column {col[name] + 1} ({name}): not a number: {s!r}")
            if not math.isfinite(v):
                raise CampaignError(f"{path}:{line}: column {col[name] + 1} ({name}): not finite: {s!r}")
            return v

        for name in ("arm", "pose", "role"):
            if rec[name] == "":
                raise CampaignError(f"{path}:{line}: column {col[name] + 1} ({name}): empty")
        if rec["role"] not in ROLES:
            raise CampaignError(f"{path}:{line}: column {col['role'] + 1} (role): {rec['role']!r} "
                                f"is not one of identification, reference")
        out = {"line": line, "arm": rec["arm"], "pose": rec["pose"], "role": rec["role"]}
        if "cycle" in col and rec["cycle"] != "":
            c = num("cycle")
            if c != int(c) or c < 1:
                raise CampaignError(f"{path}:{line}: column {col['cycle'] + 1} (cycle): must be an integer >= 1")
            out["cycle"] = int(c)
        else:
            out["cycle"] = 1
        for name in ANGLES:
            v = num(name)
            if not -360.0 <= v <= 360.0:
                raise CampaignError(f"{path}:{line}: column {col[name] + 1} ({name}): {v} outside [-360, 360]")
            out[name] = v
        for name in POSITIONS:
            out[name] = num(name)
        if math.sqrt(sum(out[n] ** 2 for n in POSITIONS)) > 5000.0:
            raise CampaignError(f"{path}:{line}: column {col['x_mm'] + 1} (x_mm..z_mm): position more than 5 m from the origin")
        for name in NUMERIC_OPTIONAL:
            if name in col and rec[name] != "":
                out[name] = num(name)
        for name in DIRS:
            if name in col and rec[name] != "":
                if rec[name] not in ("1", "+1", "-1"):
                    raise CampaignError(f"{path}:{line}: column {col[name] + 1} ({name}): {rec[name]!r} is not +1 or -1")
                out[name] = int(rec[name])
        key = (out["arm"], out["pose"], out["cycle"])
        if key in seen:
            raise CampaignError(f"{path}:{line}: duplicate (arm, pose, cycle) = {key}, first on line {seen[key]}")
        seen[key] = line
        rows.append(out)
    if not rows:
        raise CampaignError(f"{path}: header only, no data rows")
    return rows


# --------------------------------------------------------------------------------------
# Identification
# --------------------------------------------------------------------------------------
def identify(model, phi, meas, jac, repeat, tols):
    params, fk = MODELS[model]
    n_par = len(params)

    def fun(x):
        return (fk(x, phi) - meas).ravel()

    def jac_fun(x):
        return fk(x, phi, want_jac=True)[1].reshape(-1, n_par)

    kw = dict(method="lm", jac=jac_fun if jac == "analytic" else "2-point", **tols)
    x0 = np.zeros(n_par)
    res = least_squares(fun, x0, **kw)  # untimed warm-up; the timed runs give the same result
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = least_squares(fun, x0, **kw)
        times.append(time.perf_counter() - t0)
    return res, times


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", required=True, choices=sorted(MODELS))
    ap.add_argument("campaign", help="campaign CSV (DATA.md arm measurement format)")
    ap.add_argument("--repeat", type=int, default=50, help="timed least_squares calls (median reported), default 50")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--jac", choices=["analytic", "2-point"], default="analytic",
                    help="Jacobian passed to least_squares (default analytic)")
    ap.add_argument("--arm", help="arm label to use if the file holds several arms")
    ap.add_argument("--ftol", type=float, default=1e-8)
    ap.add_argument("--xtol", type=float, default=1e-8)
    ap.add_argument("--gtol", type=float, default=1e-8)
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")

    self_check()

    try:
        rows = read_campaign(args.campaign)
    except CampaignError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    ident = [r for r in rows if r["role"] == "identification"]
    arms = sorted({r["arm"] for r in ident})
    if args.arm is not None:
        ident = [r for r in ident if r["arm"] == args.arm]
    elif len(arms) > 1:
        print(f"error: identification rows of several arms ({', '.join(arms)}); choose one with --arm", file=sys.stderr)
        return 2
    params, fk = MODELS[args.model]
    if 3 * len(ident) < len(params):
        print(f"error: {len(ident)} identification rows give {3 * len(ident)} equations for "
              f"{len(params)} parameters", file=sys.stderr)
        return 2

    phi = np.array([[r[c] for c in ANGLES] for r in ident]) * DEG
    meas = np.array([[r[c] for c in POSITIONS] for r in ident]) * MM
    tols = dict(ftol=args.ftol, xtol=args.xtol, gtol=args.gtol)
    res, times = identify(args.model, phi, meas, args.jac, args.repeat, tols)

    err_mm = np.linalg.norm(fk(res.x, phi) - meas, axis=1) / MM
    err0_mm = np.linalg.norm(fk(np.zeros(len(params)), phi) - meas, axis=1) / MM
    dev = to_interface(res.x, params)
    out = {
        "model": args.model,
        "campaign": args.campaign,
        "arm": args.arm if args.arm is not None else (arms[0] if arms else None),
        "observations": len(ident),
        "poses": len({r["pose"] for r in ident}),
        "parameter_order": [n for n, _ in params],
        "units": {n: u for n, u in params},
        "deviations": {n: v for (n, _), v in zip(params, dev)},
        "rms_mm": float(np.sqrt(np.mean(err_mm ** 2))),
        "max_mm": float(np.max(err_mm)),
        "nominal_rms_mm": float(np.sqrt(np.mean(err0_mm ** 2))),
        "nominal_max_mm": float(np.max(err0_mm)),
        "solver": {
            "function": "scipy.optimize.least_squares",
            "method": "lm",
            "jacobian": args.jac,
            "x0": "zero deviations",
            "internal_units": "rad, m (1 m characteristic length); residuals in m",
            **tols,
            "status": int(res.status),
            "message": res.message,
            "nfev": int(res.nfev),
            "njev": None if res.njev is None else int(res.njev),
            "cost": float(res.cost),
        },
        "timing": {
            "what": "wall time of one least_squares call (perf_counter), after one untimed warm-up call",
            "repeat": args.repeat,
            "median_s": statistics.median(times),
            "min_s": min(times),
            "max_s": max(times),
        },
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "machine": platform.machine(),
            "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
        },
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"model {args.model} ({len(params)} parameters), arm {out['arm']}: "
          f"{out['observations']} observations from {out['poses']} poses of {args.campaign}")
    print(f"least_squares method=lm, jac={args.jac}, x0=0, ftol={args.ftol:g} xtol={args.xtol:g} "
          f"gtol={args.gtol:g}: status {res.status} ({res.message}), nfev={res.nfev}, njev={res.njev}")
    print("identified deviations:")
    for (n, u), v in zip(params, dev):
        print(f"  {n:<7} {v:+15.9f} {u}")
    print(f"position residual: RMS {out['rms_mm']:.6g} mm, max {out['max_mm']:.6g} mm "
          f"(nominal model: RMS {out['nominal_rms_mm']:.6g} mm, max {out['nominal_max_mm']:.6g} mm)")
    t = out["timing"]
    print(f"least_squares wall time: median {t['median_s'] * 1e3:.3f} ms over {t['repeat']} calls "
          f"(min {t['min_s'] * 1e3:.3f} ms, max {t['max_s'] * 1e3:.3f} ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
