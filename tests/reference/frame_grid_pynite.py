"""PyNiteFEA peer for the 10,584 DOF frame benchmark (`grid_frame(21, 5)` in
kinematics/benches/stiffness.rs): it times PyNite on that frame and compares the displacements
with `paracal stiffness solve`.

The frame: nodes n{i}_{j}_{k} at (i, j, 3k) m for i, j in 0..n and k in 0..levels, with level
0 fully fixed, and beams between neighbours along x, y and z. Every beam has E = 210e9 Pa,
G = 81e9 Pa and a thin-walled rectangular tube b = 0.1, h = 0.2, t = 0.005 m. The load on the
last node is a force of (1e3, 2e3, -5e3) N. The section constants are computed as in
kinematics/src/stiffness/elements.rs (eq. 5.42-5.48). PyNite has no shear deformation, so the
JSON sets `euler_bernoulli: true`. The JSON leaves out `rotation`, so Paracal uses its default
frame (spec.rs `default_frame`). For this grid, PyNite's default member axes give the same
frame, and the script checks that for every member.

    python3 tests/reference/frame_grid_pynite.py --write-json /tmp/grid.json \
        --paracal /work/target-ref/release/paracal

Options:
- `--write-json PATH` writes the structure JSON (StructureSpec) to PATH and the load list to
  PATH with `.loads.json` in place of `.json`. The same load can also be given inline, as
  `--load n20_20_4:1000,2000,-5000`.
- `--paracal BIN` runs `BIN stiffness solve --structure PATH --loads LOADS --json`
  `--repeat` times. It reports the process wall times and compares every node with PyNite.
- `--compare OUT.json` compares with a saved `--json` output of the CLI instead.
- `--check-stability` uses PyNite's default `check_stability=True`. This adds a nodal
  stability scan that takes O(DOF x nodes).

Never run by the Rust test suite.
"""
import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from Pynite import FEModel3D, Analysis

E, G, NU, RHO = 210e9, 81e9, 0.3, 7850.0
B, H, T = 0.1, 0.2, 0.005
LOAD = (1e3, 2e3, -5e3)


def rectangular_tube(b, h, t):
    """A, Iy, Iz, It of a thin-walled rectangular tube (elements.rs, eq. 5.42-5.48)."""
    bi, hi = b - 2 * t, h - 2 * t
    iy = (b * h**3 - bi * hi**3) / 12.0
    iz = (b**3 * h - bi**3 * hi) / 12.0
    a = 2.0 * (b + h) * t
    am = (b - t) * (h - t)
    it = 4.0 * am * am * t / (2.0 * ((b - t) + (h - t)))
    return a, iy, iz, it


def name(i, j, k):
    return f"n{i}_{j}_{k}"


def grid(n, levels):
    """Nodes and beams in the order of `grid_frame` (the bench)."""
    nodes, beams = [], []
    for k in range(levels):
        for j in range(n):
            for i in range(n):
                nodes.append((name(i, j, k), (float(i), float(j), 3.0 * k), k == 0))
                if i + 1 < n:
                    beams.append((name(i, j, k), name(i + 1, j, k)))
                if j + 1 < n:
                    beams.append((name(i, j, k), name(i, j + 1, k)))
                if k + 1 < levels:
                    beams.append((name(i, j, k), name(i, j, k + 1)))
    return nodes, beams


def default_frame(pa, pb):
    """Paracal's default element frame (spec.rs): columns are local x, y, z."""
    x = np.subtract(pb, pa, dtype=float)
    x /= np.linalg.norm(x)
    y = np.cross([0.0, 0.0, 1.0], x)
    ny = np.linalg.norm(y)
    y = y / ny if ny > 1e-9 else np.array([0.0, 1.0, 0.0])
    return np.column_stack([x, y, np.cross(x, y)])


def build(n, levels):
    nodes, beams = grid(n, levels)
    a, iy, iz, it = rectangular_tube(B, H, T)
    m = FEModel3D()
    m.add_material("steel", E, G, NU, RHO)
    m.add_section("tube", a, iy, iz, it)
    for nm, (x, y, z), fixed in nodes:
        m.add_node(nm, x, y, z)
        if fixed:
            m.def_support(nm, True, True, True, True, True, True)
    for na, nb in beams:
        m.add_member(f"{na}-{nb}", na, nb, "steel", "tube")
    top = nodes[-1][0]
    for d, v in zip(("FX", "FY", "FZ"), LOAD):
        m.add_node_load(top, d, v)
    return m, nodes, beams, top


def check_frames(m, nodes, beams):
    """PyNite's member axes (rows of T) against Paracal's default frame (columns)."""
    pos = {nm: p for nm, p, _ in nodes}
    worst = 0.0
    for na, nb in beams:
        t = m.members[f"{na}-{nb}"].T()[:3, :3]
        worst = max(worst, np.abs(t.T - default_frame(pos[na], pos[nb])).max())
    assert worst < 1e-12, f"PyNite's member axes differ from Paracal's default frame by {worst}"
    return worst


class Phases:
    """Wall time of the phases of analyze_linear, by wrapping the functions it calls."""

    def __init__(self):
        self.t = {}

    def wrap(self, owner, attr, label):
        f = getattr(owner, attr)

        def timed(*args, **kw):
            t0 = time.perf_counter()
            try:
                return f(*args, **kw)
            finally:
                self.t[label] = self.t.get(label, 0.0) + time.perf_counter() - t0

        setattr(owner, attr, timed)


def structure_json(nodes, beams):
    out = {"nodes": [], "elements": []}
    for nm, p, fixed in nodes:
        node = {"name": nm, "position": list(p)}
        if fixed:
            node["fixed"] = True
        out["nodes"].append(node)
    for na, nb in beams:
        out["elements"].append({
            "name": f"{na}-{nb}", "type": "beam", "nodes": [na, nb], "e": E, "g": G,
            "section": {"shape": "rectangular", "b": B, "h": H, "t": T},
            "euler_bernoulli": True,
        })
    return out


def loads_path(path):
    p = Path(path)
    return p.with_name(p.name[:-5] + ".loads.json" if p.name.endswith(".json") else p.name + ".loads.json")


def pynite_disp(m, nm):
    nd = m.nodes[nm]
    c = "Combo 1"
    t = [1e3 * nd.DX[c], 1e3 * nd.DY[c], 1e3 * nd.DZ[c]]
    r = [np.degrees(nd.RX[c]), np.degrees(nd.RY[c]), np.degrees(nd.RZ[c])]
    return t, r  # mm, deg as the CLI prints


def compare(m, nodes, report, show):
    ours = {nd["name"]: (nd["translation_mm"], nd["rotation_deg"]) for nd in report["nodes"]}
    assert len(ours) == len(nodes), f"CLI gave {len(ours)} nodes, PyNite has {len(nodes)}"
    pn = {nm: pynite_disp(m, nm) for nm, _, _ in nodes}
    a_t = np.array([pn[nm][0] for nm, _, _ in nodes])
    a_r = np.array([pn[nm][1] for nm, _, _ in nodes])
    b_t = np.array([ours[nm][0] for nm, _, _ in nodes])
    b_r = np.array([ours[nm][1] for nm, _, _ in nodes])
    res = {
        # The largest difference over all nodes, relative to the largest value.
        "max_translation_diff_mm": float(np.abs(a_t - b_t).max()),
        "max_rotation_diff_deg": float(np.abs(a_r - b_r).max()),
        "rel_translation": float(np.abs(a_t - b_t).max() / np.abs(b_t).max()),
        "rel_rotation": float(np.abs(a_r - b_r).max() / np.abs(b_r).max()),
        "nodes": {},
    }
    for nm in show:
        (pt, pr), (ot, orr) = pn[nm], ours[nm]
        p, o = np.array(pt + pr), np.array(ot + orr)
        # Each node's six values, relative to the largest translation and rotation at that node.
        scale = np.array([np.abs(o[:3]).max()] * 3 + [np.abs(o[3:]).max()] * 3)
        res["nodes"][nm] = {"pynite": p.tolist(), "paracal": o.tolist(),
                            "rel": float((np.abs(p - o) / scale).max())}
    return res


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=21, help="nodes per row (bench: 21)")
    ap.add_argument("--levels", type=int, default=5, help="levels, the first fixed (bench: 5)")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs (median reported)")
    ap.add_argument("--write-json", metavar="PATH")
    ap.add_argument("--paracal", metavar="BIN", help="paracal binary to run and compare")
    ap.add_argument("--compare", metavar="OUT.json", help="a saved `stiffness solve --json` output")
    ap.add_argument("--check-stability", action="store_true")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args()
    if args.paracal and not args.write_json:
        ap.error("--paracal needs --write-json PATH (the structure it solves)")

    t0 = time.perf_counter()
    m, nodes, beams, top = build(args.n, args.levels)
    build_s = time.perf_counter() - t0
    frame_err = check_frames(m, nodes, beams)
    free = sum(1 for _, _, f in nodes if not f)
    out = {
        "pynite": "PyNiteFEA 3.2.0 FEModel3D.analyze_linear(sparse=True, check_statics=False, "
                  f"check_stability={args.check_stability})",
        "nodes": len(nodes), "members": len(beams), "free_dofs": 6 * free,
        "section": dict(zip(("a", "iy", "iz", "it"), rectangular_tube(B, H, T))),
        "frame_check_max_diff": frame_err,
        "build_s": build_s,
    }

    ph = Phases()
    ph.wrap(Analysis, "_prepare_model", "prepare (renumber, descritize members)")
    ph.wrap(FEModel3D, "Ke", "assemble K (Ke)")
    ph.wrap(Analysis, "_partition", "partition K and vectors")
    ph.wrap(Analysis, "_solve_unknown_disp", "spsolve (SuperLU)")
    ph.wrap(Analysis, "_store_displacements", "store displacements")
    ph.wrap(Analysis, "_calc_reactions", "reactions")
    runs, phases = [], []
    for _ in range(args.repeat):
        ph.t = {}
        t0 = time.perf_counter()
        m.analyze_linear(check_stability=args.check_stability, check_statics=False, sparse=True)
        runs.append(time.perf_counter() - t0)
        ph.t["rest (FER, P, bookkeeping)"] = runs[-1] - sum(ph.t.values())
        phases.append(ph.t)
    k = runs.index(sorted(runs)[len(runs) // 2])
    out["analyze_s"] = runs
    out["analyze_median_s"] = statistics.median(runs)
    out["phases_of_median_run_s"] = phases[k]

    if args.write_json:
        p = Path(args.write_json)
        p.write_text(json.dumps(structure_json(nodes, beams)) + "\n")
        lp = loads_path(p)
        lp.write_text(json.dumps([{"node": top, "force": list(LOAD)}]) + "\n")
        out["structure_json"], out["loads_json"] = str(p), str(lp)

    report = None
    if args.paracal:
        cmd = [args.paracal, "stiffness", "solve", "--structure", args.write_json,
               "--loads", out["loads_json"], "--json"]
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            r = subprocess.run(cmd, capture_output=True, text=True)
            walls.append(time.perf_counter() - t0)
            if r.returncode != 0:
                sys.exit(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr}")
        report = json.loads(r.stdout)
        out["paracal_cmd"] = " ".join(cmd)
        out["paracal_wall_s"] = walls
        out["paracal_wall_median_s"] = statistics.median(walls)
    elif args.compare:
        report = json.loads(Path(args.compare).read_text())
    if report is not None:
        out["paracal_dofs"] = report["dofs"]
        out["paracal_method"] = report["method"]
        last = args.n - 1
        mid = args.n // 2
        show = [top, name(last, last, 1), name(0, last, args.levels - 1),
                name(last, 0, args.levels - 1), name(mid, mid, args.levels // 2 + 1),
                name(0, 0, 1)]
        out["comparison"] = compare(m, nodes, report, [s for s in dict.fromkeys(show)])

    if args.json:
        print(json.dumps(out, indent=1))
        return
    print(f"grid {args.n} x {args.n} x {args.levels}: {out['nodes']} nodes, {out['members']} "
          f"members, {out['free_dofs']} free DOF; member axes match Paracal's default frame "
          f"(max diff {frame_err:.1e})")
    s = out["section"]
    print(f"section A {s['a']:.6e} m^2, Iy {s['iy']:.6e}, Iz {s['iz']:.6e}, It {s['it']:.6e} m^4")
    print(f"PyNite model build {1e3 * build_s:.0f} ms")
    print(f"PyNite analyze_linear: median {1e3 * out['analyze_median_s']:.0f} ms of "
          + ", ".join(f"{1e3 * t:.0f}" for t in runs) + " ms")
    for label, t in out["phases_of_median_run_s"].items():
        print(f"  {label:<40} {1e3 * t:8.0f} ms")
    if "paracal_wall_s" in out:
        print(f"paracal CLI process wall: median {1e3 * out['paracal_wall_median_s']:.0f} ms of "
              + ", ".join(f"{1e3 * t:.0f}" for t in out["paracal_wall_s"]) + " ms")
    if "comparison" in out:
        c = out["comparison"]
        print(f"paracal: {out['paracal_dofs']} DOF, {out['paracal_method']}")
        print(f"all nodes: max |diff| {c['max_translation_diff_mm']:.3e} mm "
              f"(rel {c['rel_translation']:.2e} of the largest), "
              f"{c['max_rotation_diff_deg']:.3e} deg (rel {c['rel_rotation']:.2e})")
        print(f"{'node':<10} {'':7} {'ux mm':>13} {'uy mm':>13} {'uz mm':>13} "
              f"{'rx deg':>13} {'ry deg':>13} {'rz deg':>13}  rel")
        for nm, v in c["nodes"].items():
            print(f"{nm:<10} {'PyNite':7} " + " ".join(f"{x:13.6e}" for x in v["pynite"]))
            print(f"{'':<10} {'Paracal':7} " + " ".join(f"{x:13.6e}" for x in v["paracal"])
                  + f"  {v['rel']:.1e}")


if __name__ == "__main__":
    main()
