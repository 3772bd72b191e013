"""Peer for the stiffness model: a 3D frame solved by PyNiteFEA (pip install PyNiteFEA).

Writes kinematics/tests/kinematics/fixtures/frame_pynite.json: the structure in Paracal's
structure JSON (each member's frame taken from PyNite's own transformation matrix, so local y/z
and so Iy/Iz mean the same in both), the loads and PyNite's node displacements. The Rust test
`stiffness::pynite_frame_peer` compares within 1e-6 relative. Never run by the Rust test suite.

Run from the repository root:  python3 tests/reference/frame_pynite.py
"""
import json
import time
from pathlib import Path

from Pynite import FEModel3D

E, G = 200e9, 77e9
A, IY, IZ, J = 5e-3, 2e-5, 8e-5, 1e-5


def build():
    m = FEModel3D()
    m.add_material("steel", E, G, 0.3, 7850.0)
    m.add_section("sec", A, IY, IZ, J)
    # Two storeys of a 4 x 3 m box (z up), plus a roof apex: 13 nodes.
    corners = [(0, 0), (4, 0), (4, 3), (0, 3)]
    nodes = {}
    for lvl, z in enumerate([0.0, 3.0, 6.0]):
        for c, (x, y) in enumerate(corners):
            name = f"N{lvl}{c}"
            nodes[name] = (x, y, z)
    nodes["APEX"] = (2.0, 1.5, 7.5)
    for n, (x, y, z) in nodes.items():
        m.add_node(n, x, y, z)
    members = []
    for lvl in range(2):
        for c in range(4):
            members.append((f"C{lvl}{c}", f"N{lvl}{c}", f"N{lvl + 1}{c}"))  # columns
    for lvl in (1, 2):
        for c in range(4):
            members.append((f"B{lvl}{c}", f"N{lvl}{c}", f"N{lvl}{(c + 1) % 4}"))  # beams
    members += [
        ("D0", "N00", "N11"), ("D1", "N12", "N03"),  # storey 1 braces
        ("D2", "N11", "N22"), ("D3", "N23", "N10"),  # storey 2 braces, skewed
        ("D4", "N10", "N12"),  # floor diagonal
    ]
    for c in range(4):
        members.append((f"R{c}", f"N2{c}", "APEX"))  # roof rafters
    for name, i, j in members:
        m.add_member(name, i, j, "steel", "sec")
    for c in range(4):
        m.def_support(f"N0{c}", True, True, True, True, True, True)
    loads = [
        ("APEX", "FZ", -20e3), ("APEX", "FX", 5e3),
        ("N21", "FY", 8e3), ("N22", "FX", -3e3), ("N13", "FZ", -12e3),
        ("N12", "MX", 2e3), ("N20", "MZ", -1.5e3),
    ]
    for n, d, v in loads:
        m.add_node_load(n, d, v)
    return m, nodes, members, loads


def main():
    m, nodes, members, loads = build()
    t0 = time.perf_counter()
    m.analyze_linear(check_statics=True)
    t1 = time.perf_counter()
    structure = {"nodes": [], "elements": []}
    for n, (x, y, z) in nodes.items():
        node = {"name": n, "position": [x, y, z]}
        if n.startswith("N0"):
            node["fixed"] = True
        structure["nodes"].append(node)
    for name, i, j in members:
        t = m.members[name].T()[:3, :3]  # rows: local x, y, z in global
        rot = [[float(t[c][r]) for c in range(3)] for r in range(3)]  # columns: local axes
        structure["elements"].append({
            "name": name, "type": "beam", "nodes": [i, j], "e": E, "g": G,
            "euler_bernoulli": True, "rotation": rot,
            "section": {"shape": "general", "a": A, "iy": IY, "iz": IZ, "it": J},
        })
    idx = {"FX": 0, "FY": 1, "FZ": 2, "MX": 3, "MY": 4, "MZ": 5}
    load_json = {}
    for n, d, v in loads:
        entry = load_json.setdefault(n, {"node": n, "force": [0.0] * 3, "moment": [0.0] * 3})
        k = idx[d]
        (entry["force"] if k < 3 else entry["moment"])[k % 3] += v
    disp = {}
    for n in nodes:
        nd = m.nodes[n]
        disp[n] = [nd.DX["Combo 1"], nd.DY["Combo 1"], nd.DZ["Combo 1"],
                   nd.RX["Combo 1"], nd.RY["Combo 1"], nd.RZ["Combo 1"]]
    out = {
        "source": "PyNiteFEA 3.2.0, FEModel3D.analyze_linear (Euler-Bernoulli frame members)",
        "pynite_solve_seconds": t1 - t0,
        "structure": structure,
        "loads": list(load_json.values()),
        "displacements": disp,
    }
    path = Path("kinematics/tests/kinematics/fixtures/frame_pynite.json")
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"{len(nodes)} nodes, {len(members)} members; PyNite analyze_linear {1e3 * (t1 - t0):.1f} ms; wrote {path}")


if __name__ == "__main__":
    main()
