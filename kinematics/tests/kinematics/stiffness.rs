//! Stiffness model (thesis section 5): closed forms, the thesis' 1-DOF example, Logan's space
//! frame, a PyNiteFEA peer, mechanisms, the PARAGRIP arm.

use kinematics::runner::Sequential;
use std::sync::Arc;

use kinematics::stiffness::elements::{Beam, Predefined, Section, SectionProperties, Stiffness};
use kinematics::stiffness::spec::parse_structure;
use kinematics::stiffness::{Member, Node, NodeLoad, SolveOptions, StiffnessError, Structure};
use nalgebra::{Matrix3, Vector3};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn cantilever_json(extra_joint: bool) -> String {
    // E = 11e9 Pa, G = 0.69e9 Pa, 0.2 x 0.6 m, k = 5/6, L = 3 m (the issue's numbers).
    let beam = |name: &str, a: &str, b: &str| {
        format!(
            r#"{{"name": "{name}", "type": "beam", "nodes": ["{a}", "{b}"], "e": 11e9, "g": 0.69e9,
               "shear_factor": 0.8333333333333334,
               "section": {{"shape": "general", "a": 0.12, "iy": 3.6e-3, "iz": 4.0e-4, "it": 1.5e-3}}}}"#
        )
    };
    if extra_joint {
        // Two halves joined by a predefined element with every value unspecified (rigid).
        format!(
            r#"{{"nodes": [{{"name": "base", "position": [0,0,0], "fixed": true}},
                          {{"name": "m1", "position": [1.5,0,0]}},
                          {{"name": "m2", "position": [1.5,0,0]}},
                          {{"name": "tip", "position": [3,0,0]}}],
                "elements": [{}, {{"name": "joint", "type": "predefined", "nodes": ["m1", "m2"]}}, {}]}}"#,
            beam("b1", "base", "m1"),
            beam("b2", "m2", "tip")
        )
    } else {
        format!(
            r#"{{"nodes": [{{"name": "base", "position": [0,0,0], "fixed": true}},
                          {{"name": "tip", "position": [3,0,0]}}],
                "elements": [{}]}}"#,
            beam("b", "base", "tip")
        )
    }
}

#[test]
fn cantilever_timoshenko_closed_form() {
    let (e, g, a, iy, iz, it, k, l): (f64, f64, f64, f64, f64, f64, f64, f64) =
        (11e9, 0.69e9, 0.12, 3.6e-3, 4.0e-4, 1.5e-3, 5.0 / 6.0, 3.0);
    for joint in [false, true] {
        let s = parse_structure(&cantilever_json(joint)).unwrap();
        let tip = s.nodes.len() - 1;
        let p = 10e3;
        // bending + shear in z (about y): the issue's value
        let sol = s
            .solve(
                &[NodeLoad::force(tip, Vector3::new(0.0, 0.0, -p))],
                &SolveOptions::default(),
            )
            .unwrap();
        let w = -sol.displacements[tip][2];
        let closed = p * l.powi(3) / (3.0 * e * iy) + p * l / (k * g * a);
        // The issue prints 8 digits, 2.7075099e-3 m: within half a unit of the last.
        assert!((w - 2.7075099e-3).abs() <= 0.5e-10, "tip {w}");
        assert!(rel(w, closed) < 1e-12, "tip {w} vs {closed}");
        // rotation at the tip: P L^2 / 2EI
        assert!(rel(sol.displacements[tip][4], p * l * l / (2.0 * e * iy)) < 1e-12);
        // bending in y (about z)
        let sol = s
            .solve(
                &[NodeLoad::force(tip, Vector3::new(0.0, p, 0.0))],
                &SolveOptions::default(),
            )
            .unwrap();
        let closed = p * l.powi(3) / (3.0 * e * iz) + p * l / (k * g * a);
        assert!(rel(sol.displacements[tip][1], closed) < 1e-12);
        // axial and torsion
        let load = NodeLoad {
            node: tip,
            force: Vector3::new(p, 0.0, 0.0),
            moment: Vector3::new(2e3, 0.0, 0.0),
            point: None,
        };
        let sol = s.solve(&[load], &SolveOptions::default()).unwrap();
        assert!(rel(sol.displacements[tip][0], p * l / (e * a)) < 1e-12);
        assert!(rel(sol.displacements[tip][3], 2e3 * l / (g * it)) < 1e-12);
        // The rigid joint is eliminated exactly: 6 DOFs fewer, no penalty error.
        assert_eq!(sol.dofs, if joint { 12 } else { 6 });
    }
}

#[test]
fn cut_loads_of_a_statically_determinate_chain_carry_the_load() {
    // Every element of the cantilever (with the rigid joint between its halves) carries the
    // whole tip load P; the beams' bending moment about y at their element origin is P times
    // the lever arm from the origin to the tip. The rigid joint's loads are not computed.
    let s = parse_structure(&cantilever_json(true)).unwrap();
    let p = 10e3;
    let tip = s.nodes.len() - 1;
    let loads = [NodeLoad::force(tip, Vector3::new(0.0, 0.0, -p))];
    let report =
        kinematics::stiffness::studies::solve_report(&s, &loads, "cantilever", None).unwrap();
    assert_eq!(report.elements.len(), 3);
    assert_eq!(report.last_change, 0.0);
    for (e, m) in report.elements.iter().zip(&s.members) {
        if e.kind == "predefined" {
            assert!(
                e.force_n.iter().chain(&e.moment_nm).all(|v| v.is_none()),
                "{e:?}"
            );
            continue;
        }
        let f = e.force_n.map(|v| v.unwrap());
        // Statically determinate, so equilibrium alone fixes the cut loads and they err by
        // rounding only; 1e-9 is the relative residual at which the solver accepts a
        // solution at all (`SolveOptions::residual_tolerance`).
        assert!(rel(f[2].abs(), p) < 1e-9, "{}: {f:?}", e.name);
        assert!(
            f[0].abs() < 1e-9 * p && f[1].abs() < 1e-9 * p,
            "{}: {f:?}",
            e.name
        );
        let lever = 3.0 - m.position.x;
        let my = e.moment_nm[1].unwrap();
        assert!(
            rel(my.abs(), p * lever) < 1e-9,
            "{}: My {my}, lever {lever}",
            e.name
        );
    }
    assert_eq!(
        report.elements[0].nodes,
        ["base".to_string(), "m1".to_string()]
    );
}

#[test]
fn influence_of_a_structure_of_ones_own() {
    // Two translational springs in series (rotations rigid), 1000 and 3000 N/m, and a third
    // element without a group (the JSON's default group is the element type), parallel to
    // the second and as stiff: the tip moves
    // 10/1000 + 10/6000 m under 10 N; the first spring alone gives 6/7 of it.
    let s = parse_structure(
        r#"{"nodes": [{"name": "base", "fixed": true}, {"name": "mid", "position": [1, 0, 0]},
                      {"name": "tip", "position": [2, 0, 0]}],
            "elements": [
              {"name": "a", "group": "soft", "type": "predefined", "nodes": ["base", "mid"],
               "kx": 1000, "ky": 1000, "kz": 1000},
              {"name": "b", "group": "springs", "type": "predefined", "nodes": ["mid", "tip"],
               "kx": 3000, "ky": 3000, "kz": 3000},
              {"name": "c", "type": "predefined", "nodes": ["mid", "tip"],
               "kx": 3000, "ky": 3000, "kz": 3000}]}"#,
    )
    .unwrap();
    let loads = [NodeLoad::force(2, Vector3::new(0.0, 0.0, -10.0))];
    let r = kinematics::stiffness::studies::structure_influence(&s, &loads, "series", 2).unwrap();
    assert_eq!(r.at, "tip");
    let total = 10.0 / 1000.0 + 10.0 / 6000.0;
    assert!(rel(-r.displacement_mm[2], 1e3 * total) < 1e-12);
    let names: Vec<&str> = r.groups.iter().map(|g| g.name.as_str()).collect();
    assert_eq!(names, ["soft", "springs", "predefined"]);
    // One at a time, the rest rigid (eq. 5.57): a alone gives 10/1000 m, 6/7 of the total;
    // b alone gives nothing, since c in parallel is then rigid, and so does c alone (the
    // method's known blind spot for parallel load paths, docs/stiffness.md).
    let ratios = [0.01 / total, 0.0, 0.0];
    for (list, what) in [(&r.groups, "group"), (&r.elements, "element")] {
        for (g, want) in list.iter().zip(ratios) {
            assert!((g.ratio - want).abs() < 1e-12, "{what} {g:?}");
            assert!((g.share - want / ratios[0]).abs() < 1e-12, "{what} {g:?}");
        }
    }
    assert_eq!(r.elements[2].group, "predefined");
}

#[test]
fn beam_section_constants() {
    // eq. 5.42-5.48
    let r = Section::Rectangular {
        b: 0.05,
        h: 0.07,
        t: 0.003,
    }
    .properties();
    assert!(
        rel(
            r.iy,
            (0.05 * 0.07f64.powi(3) - 0.044 * 0.064f64.powi(3)) / 12.0
        ) < 1e-12
    );
    assert!(
        rel(
            r.iz,
            (0.05f64.powi(3) * 0.07 - 0.044f64.powi(3) * 0.064) / 12.0
        ) < 1e-12
    );
    assert!(rel(r.a, 2.0 * 0.12 * 0.003) < 1e-12);
    let c = Section::Round { d: 0.013, t: 0.002 }.properties();
    let i = std::f64::consts::PI / 64.0 * (0.013f64.powi(4) - 0.009f64.powi(4));
    assert!(rel(c.iy, i) < 1e-12 && rel(c.it, 2.0 * i) < 1e-12);
}

#[test]
fn logan_space_frame_example_5_8() {
    // Logan, A First Course in the Finite Element Method, example 5.8 (kip, in).
    let json = r#"{"nodes": [
        {"name": "1", "position": [0, 0, 0]},
        {"name": "2", "position": [-100, 0, 0], "fixed": true},
        {"name": "3", "position": [0, 0, -100], "fixed": true},
        {"name": "4", "position": [0, -100, 0], "fixed": true}],
      "elements": [
        {"name": "e1", "type": "beam", "nodes": ["2", "1"], "e": 30000, "g": 10000, "euler_bernoulli": true,
         "section": {"shape": "general", "a": 10, "iy": 100, "iz": 100, "it": 50}},
        {"name": "e2", "type": "beam", "nodes": ["3", "1"], "e": 30000, "g": 10000, "euler_bernoulli": true,
         "section": {"shape": "general", "a": 10, "iy": 100, "iz": 100, "it": 50}},
        {"name": "e3", "type": "beam", "nodes": ["4", "1"], "e": 30000, "g": 10000, "euler_bernoulli": true,
         "section": {"shape": "general", "a": 10, "iy": 100, "iz": 100, "it": 50}}]}"#;
    let s = parse_structure(json).unwrap();
    let load = NodeLoad {
        node: 0,
        force: Vector3::new(0.0, -50.0, 0.0),
        moment: Vector3::new(-1000.0, 0.0, 0.0),
        point: None,
    };
    let d = s
        .solve(&[load], &SolveOptions::default())
        .unwrap()
        .displacements[0];
    let logan = [7.098e-5, -0.014, -2.352e-3, -3.996e-3, 1.78e-5, -1.033e-4];
    // A unit of the last digit Logan prints for each (7.098e-5 to 1e-8, -0.014 to 1e-3, ...):
    // ours rounds to his printed values, within half a unit.
    let unit = [1e-8, 1e-3, 1e-6, 1e-6, 1e-7, 1e-7];
    for i in 0..6 {
        assert!(
            (d[i] - logan[i]).abs() <= 0.5 * unit[i],
            "dof {i}: {} vs {}",
            d[i],
            logan[i]
        );
    }
}

fn diag_element(k: [f64; 6]) -> Arc<Predefined> {
    Arc::new(Predefined {
        k: k.map(Stiffness::Value),
    })
}

/// The thesis' 1-DOF example (Figure 5-7, Annex 9.4): link 1, drive 2, element 3 at 30 deg, all
/// nodes generalised at the origin O.
fn one_dof_example(l: f64) -> (Structure, [[f64; 6]; 3]) {
    let k1 = [11.0, 12.0, 13.0, 14.0, 15.0, 16.0];
    let k2 = [21.0, 22.0, 23.0, 24.0, 0.0, 26.0];
    let k3 = [31.0, 32.0, 33.0, 34.0, 35.0, 36.0];
    let node = |n: &str, fixed| Node {
        name: n.into(),
        position: Vector3::zeros(),
        fixed: [fixed; 6],
    };
    let c30 = 30f64.to_radians().cos();
    let s30 = 30f64.to_radians().sin();
    let r3 = Matrix3::new(c30, 0.0, -s30, 0.0, 1.0, 0.0, s30, 0.0, c30); // eq. 9.32
    let s = Structure {
        nodes: vec![
            node("0", true),
            node("1", false),
            node("2", false),
            node("3", false),
        ],
        members: vec![
            Member::new(
                "link 1",
                "",
                (0, 1),
                Vector3::new(l / 2.0, 0.0, 0.0),
                Matrix3::identity(),
                diag_element(k1),
            ),
            Member::new(
                "drive 2",
                "",
                (1, 2),
                Vector3::new(l, 0.0, 0.0),
                Matrix3::identity(),
                diag_element(k2),
            ),
            Member::new(
                "element 3",
                "",
                (2, 3),
                Vector3::new((1.0 + c30 / 2.0) * l, 0.0, 0.25 * l),
                r3,
                diag_element(k3),
            ),
        ],
    };
    (s, [k1, k2, k3])
}

#[test]
fn thesis_one_dof_example_term_by_term() {
    let l = 0.7;
    let (s, [k1, k2, k3]) = one_dof_example(l);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
    // eq. 5.25
    let g1 = s.generalised_matrix(0);
    let e25 = [
        ((0, 0), k1[0]),
        ((1, 1), k1[1]),
        ((1, 5), l / 2.0 * k1[1]),
        ((2, 2), k1[2]),
        ((2, 4), -l / 2.0 * k1[2]),
        ((3, 3), k1[3]),
        ((4, 4), l * l / 4.0 * k1[2] + k1[4]),
        ((5, 5), l * l / 4.0 * k1[1] + k1[5]),
    ];
    for ((i, j), v) in e25 {
        assert!(
            close(g1[(i, j)], v) && close(g1[(j, i)], v),
            "5.25 ({i},{j})"
        );
    }
    assert_eq!(g1.iter().filter(|v| v.abs() > 0.0).count(), 10);
    // eq. 5.27
    let g2 = s.generalised_matrix(1);
    let e27 = [
        ((0, 0), k2[0]),
        ((1, 1), k2[1]),
        ((1, 5), l * k2[1]),
        ((2, 2), k2[2]),
        ((2, 4), -l * k2[2]),
        ((3, 3), k2[3]),
        ((4, 4), l * l * k2[2]),
        ((5, 5), l * l * k2[1] + k2[5]),
    ];
    for ((i, j), v) in e27 {
        assert!(
            close(g2[(i, j)], v) && close(g2[(j, i)], v),
            "5.27 ({i},{j})"
        );
    }
    // eq. 5.29, the terms the thesis prints with their 2-digit coefficients
    let g3 = s.generalised_matrix(2);
    let (c, sn) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    assert!(close(g3[(0, 0)], c * c * k3[0] + sn * sn * k3[2])); // 0.25 (3 k3x + k3z)
    assert!(close(g3[(0, 2)], c * sn * (k3[0] - k3[2]))); // 0.43 (k3x - k3z)
    assert!(close(g3[(1, 1)], k3[1]));
    assert!(close(g3[(2, 2)], sn * sn * k3[0] + c * c * k3[2])); // 0.25 (k3x + 3 k3z)
    assert!((g3[(0, 0)] - 0.25 * (3.0 * k3[0] + k3[2])).abs() < 1e-12);
    // The thesis prints cos 30 sin 30 = 0.4330 as 0.43: half a unit of its second digit.
    assert!((g3[(0, 2)] - 0.43 * (k3[0] - k3[2])).abs() <= 0.005 * (k3[2] - k3[0]).abs());
    // eq. 5.34: link 1 and drive 2 assembled, base rows removed (nodes 1 and 2).
    let (s12, _) = {
        let (mut s, k) = one_dof_example(l);
        s.members.truncate(2);
        s.nodes.truncate(3);
        (s, k)
    };
    let full = s12.full_matrix();
    let k = full.view((6, 6), (12, 12));
    let e34 = [
        ((0, 0), k1[0] + k2[0]),
        ((0, 6), -k2[0]),
        ((1, 1), k1[1] + k2[1]),
        ((1, 5), l / 2.0 * k1[1] + l * k2[1]),
        ((1, 7), -k2[1]),
        ((1, 11), -l * k2[1]),
        ((2, 2), k1[2] + k2[2]),
        ((2, 4), -l / 2.0 * k1[2] - l * k2[2]),
        ((2, 8), -k2[2]),
        ((2, 10), l * k2[2]),
        ((3, 3), k1[3] + k2[3]),
        ((3, 9), -k2[3]),
        ((4, 4), l * l / 4.0 * k1[2] + k1[4] + l * l * k2[2]),
        ((4, 8), l * k2[2]),
        ((4, 10), -l * l * k2[2]),
        ((5, 5), l * l / 4.0 * k1[1] + k1[5] + l * l * k2[1] + k2[5]),
        ((5, 7), -l * k2[1]),
        ((5, 11), -l * l * k2[1] - k2[5]),
        ((6, 6), k2[0]),
        ((7, 7), k2[1]),
        ((7, 11), l * k2[1]),
        ((8, 8), k2[2]),
        ((8, 10), -l * k2[2]),
        ((9, 9), k2[3]),
        ((10, 10), l * l * k2[2]),
        ((11, 11), l * l * k2[1] + k2[5]),
    ];
    for ((i, j), v) in e34 {
        assert!(
            close(k[(i, j)], v) && close(k[(j, i)], v),
            "5.34 ({i},{j}): {} vs {v}",
            k[(i, j)]
        );
    }
    let listed: usize = e34
        .iter()
        .map(|((i, j), _)| if i == j { 1 } else { 2 })
        .sum();
    assert_eq!(
        k.iter().filter(|v| v.abs() > 0.0).count(),
        listed,
        "no other entries in 5.34"
    );
    // The structure's one DOF is drive 2's free rotation about y (k2 has 0 there): a vertical
    // load on node 3 drives it, so it is reported as a mechanism whose free motion is the rigid
    // rotation of nodes 2 and 3 about drive 2's axis through (l, 0, 0): uz at O = l * ry.
    match s.solve(
        &[NodeLoad::force(3, Vector3::new(0.0, 0.0, -1.0))],
        &SolveOptions::default(),
    ) {
        Err(StiffnessError::Mechanism { motion, .. }) => {
            let get = |n: &str, d: &str| {
                motion
                    .iter()
                    .find(|m| m.0 == n && m.1 == d)
                    .map_or(0.0, |m| m.2)
            };
            assert!(close(get("2", "ry"), get("3", "ry")), "{motion:?}");
            assert!(close(get("3", "uz"), l * get("3", "ry")), "{motion:?}");
            // Node 1 is held to the base by link 1 (stiff in every direction), so it takes
            // no part in the motion: at most rounding against the motion's unit entries.
            assert!(get("1", "ry").abs() < 1e-9, "{motion:?}");
        }
        other => panic!("expected the mechanism, got {other:?}"),
    }
}

fn hinged_cantilever(hinge_free_ry: bool) -> Structure {
    let p = SectionProperties {
        a: 1e-3,
        iy: 1e-7,
        iz: 1e-7,
        it: 2e-7,
    };
    let beam = Arc::new(Beam {
        length: 0.5,
        e: 70e9,
        g: 26e9,
        section: p,
        shear_factor: 1.0,
    });
    let node = |n: &str, x: f64, fixed| Node {
        name: n.into(),
        position: Vector3::new(x, 0.0, 0.0),
        fixed: [fixed; 6],
    };
    let mut k = [Stiffness::RIGID; 6];
    if hinge_free_ry {
        k[4] = Stiffness::FREE;
    }
    Structure {
        nodes: vec![
            node("base", 0.0, true),
            node("a", 0.5, false),
            node("b", 0.5, false),
            node("tip", 1.0, false),
        ],
        members: vec![
            Member::new(
                "beam 1",
                "links",
                (0, 1),
                Vector3::new(0.25, 0.0, 0.0),
                Matrix3::identity(),
                beam.clone(),
            ),
            Member::new(
                "hinge",
                "joints",
                (1, 2),
                Vector3::new(0.5, 0.0, 0.0),
                Matrix3::identity(),
                Arc::new(Predefined { k }),
            ),
            Member::new(
                "beam 2",
                "links",
                (2, 3),
                Vector3::new(0.75, 0.0, 0.0),
                Matrix3::identity(),
                beam,
            ),
        ],
    }
}

/// A spring whose local matrix is not symmetric: `k` on the diagonal and `c` coupling a
/// transverse load (y) into an axial displacement (x), as a user element might.
#[derive(Debug)]
struct CoupledSpring {
    k: f64,
    c: f64,
}

impl kinematics::stiffness::elements::Element for CoupledSpring {
    fn kind(&self) -> &'static str {
        "coupled spring"
    }
    fn local_stiffness(&self, _: Option<&nalgebra::Vector6<f64>>) -> nalgebra::Matrix6<f64> {
        let mut k = nalgebra::Matrix6::identity() * self.k;
        k[(0, 1)] = self.c;
        k
    }
}

#[test]
fn indefinite_and_non_symmetric_systems_are_solved_by_lu() {
    // Every node and member at the origin (as in the thesis' 1-DOF example), so each member
    // is a 6-DOF spring between its nodes.
    let node = |n: &str, fixed| Node {
        name: n.into(),
        position: Vector3::zeros(),
        fixed: [fixed; 6],
    };
    let spring = |name: &str, nodes, element| {
        Member::new(
            name,
            "",
            nodes,
            Vector3::zeros(),
            Matrix3::identity(),
            element,
        )
    };
    let f = Vector3::new(0.0, 0.0, -10.0);
    // Springs of 2 and -4 in series: indefinite (the pivot of the second node is negative),
    // but regular; the tip moves f (1/2 - 1/4), the middle node f / 2.
    let s = Structure {
        nodes: vec![node("base", true), node("mid", false), node("tip", false)],
        members: vec![
            spring("a", (0, 1), diag_element([2.0; 6])),
            spring("b", (1, 2), diag_element([-4.0; 6])),
        ],
    };
    let sol = s
        .solve(&[NodeLoad::force(2, f)], &SolveOptions::default())
        .unwrap();
    assert_eq!(sol.method, "dense lu");
    assert!(rel(sol.displacements[2][2], -10.0 * (0.5 - 0.25)) < 1e-12);
    assert!(rel(sol.displacements[1][2], -10.0 * 0.5) < 1e-12);
    // A non-symmetric element: K = k, so x = k^-1 f: a transverse force F_y = 10 moves the
    // node 10 / k in y and -c 10 / k^2 in x.
    let s = Structure {
        nodes: vec![node("base", true), node("end", false)],
        members: vec![spring(
            "c",
            (0, 1),
            Arc::new(CoupledSpring { k: 5.0, c: 2.0 }),
        )],
    };
    let sol = s
        .solve(
            &[NodeLoad::force(1, Vector3::new(0.0, 10.0, 0.0))],
            &SolveOptions::default(),
        )
        .unwrap();
    assert_eq!(sol.method, "dense lu");
    assert!(rel(sol.displacements[1][1], 10.0 / 5.0) < 1e-12);
    assert!(rel(sol.displacements[1][0], -2.0 * 10.0 / 25.0) < 1e-12);
}

#[test]
fn released_joint_is_a_mechanism() {
    let opts = SolveOptions::default();
    let s = hinged_cantilever(true);
    let down = [NodeLoad::force(3, Vector3::new(0.0, 0.0, -10.0))];
    match s.solve(&down, &opts) {
        Err(StiffnessError::Mechanism { motion, .. }) => {
            // The free motion: beam 2 turns about the hinge; the tip moves in z.
            assert!(
                motion.iter().any(|(n, d, _)| n == "tip" && *d == "uz"),
                "{motion:?}"
            );
            assert!(motion.iter().all(|(n, _, _)| n != "a"), "{motion:?}");
        }
        other => panic!("expected a mechanism, got {other:?}"),
    }
    // An axial load does no work on that motion: solved, the free motion reported.
    let axial = [NodeLoad::force(3, Vector3::new(10.0, 0.0, 0.0))];
    let sol = s.solve(&axial, &opts).unwrap();
    assert_eq!(sol.free_modes, 1);
    // Closed forms (axial F L / E A here, the cantilever below): rounding only, within the
    // solver's accepted relative residual (`SolveOptions::residual_tolerance`, 1e-9).
    assert!(rel(sol.displacements[3][0], 10.0 * 1.0 / (70e9 * 1e-3)) < 1e-9);
    // With the hinge locked it is a cantilever again.
    let sol = hinged_cantilever(false).solve(&down, &opts).unwrap();
    assert_eq!(sol.free_modes, 0);
    let closed = 10.0 / (3.0 * 70e9 * 1e-7) + 10.0 / (26e9 * 1e-3);
    assert!(rel(-sol.displacements[3][2], closed) < 1e-9);
}

#[test]
fn structure_json_errors_name_the_element() {
    // A misspelt field is refused, not dropped (it would leave the direction rigid).
    let spring = |field: &str| {
        format!(
            r#"{{"nodes": [{{"name": "a", "fixed": true}}, {{"name": "b"}}],
                "elements": [{{"name": "s", "type": "predefined", "nodes": ["a", "b"], "kx": 1e3,
                               "ky": 1e3, "{field}": 1e3, "krx": 1, "kry": 1, "krz": 1}}]}}"#
        )
    };
    assert!(parse_structure(&spring("kz")).is_ok());
    for typo in ["kZ", "grop"] {
        let e = parse_structure(&spring(typo)).unwrap_err().to_string();
        assert!(
            e.contains("element 's'") && e.contains(&format!("unknown field `{typo}`")),
            "{e}"
        );
    }
    let e = parse_structure(&spring("kZ")).unwrap_err().to_string();
    assert!(e.contains("line 3"), "{e}");
    let e = parse_structure(r#"{"nodes": [{"name": "a"}], "elements": [{"name": "x", "type": "predefined", "nodes": ["a", "q"]}]}"#)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("element 'x'") && e.contains("unknown node 'q'"),
        "{e}"
    );
    let e = parse_structure(
        r#"{"nodes": [{"name": "a"}, {"name": "b", "position": [1,0,0]}],
            "elements": [{"name": "bad", "type": "beam", "nodes": ["a", "b"], "e": 1e9, "g": 1e9,
                          "section": {"shape": "rectangular", "b": 0.05, "h": 0.07, "t": 0.03}}]}"#,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("element 'bad'") && e.contains("wall thickness"),
        "{e}"
    );
    let e = parse_structure(r#"{"nodes": [{"name": "a", "fixed": ["uq"]}], "elements": []}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("node 'a'") && e.contains("uq"), "{e}");
    assert!(parse_structure("{").is_err());
}

/// `fixtures/frame_pynite.json` (written by `tests/reference/frame_pynite.py`): the whole
/// file, its structure and its loads.
fn pynite_fixture() -> (
    serde_json::Value,
    kinematics::stiffness::spec::StructureSpec,
    Vec<kinematics::stiffness::spec::LoadSpec>,
) {
    let v: serde_json::Value =
        serde_json::from_str(include_str!("fixtures/frame_pynite.json")).unwrap();
    let spec = serde_json::from_value(v["structure"].clone()).unwrap();
    let loads = serde_json::from_value(v["loads"].clone()).unwrap();
    (v, spec, loads)
}

#[test]
fn pynite_frame_peer() {
    // tests/reference/frame_pynite.py: 13 nodes, 25 members in mixed orientations, 4 fixed
    // supports, forces and moments; PyNiteFEA's displacements as the reference.
    let (v, spec, loads) = pynite_fixture();
    // A guard that the fixture is the script's frame and not a stub: the script writes 25
    // members, and 10 is well below that yet more than a trivial frame.
    assert!(spec.elements.len() >= 10);
    let s = spec.build().unwrap();
    let sol = s
        .solve(&spec.loads(&loads).unwrap(), &SolveOptions::default())
        .unwrap();
    let reference = v["displacements"].as_object().unwrap();
    let mut scale = [0.0f64; 2];
    for d in reference.values() {
        for i in 0..6 {
            let x = d[i].as_f64().unwrap().abs();
            scale[i / 3] = scale[i / 3].max(x);
        }
    }
    // A guard, not a tolerance: the comparison below is relative to the largest
    // translation, so it needs one well above rounding. The script's loads move the frame
    // by 6.5e-4 m; 1e-4 m (0.1 mm) is far above the 1e-12 of the comparison.
    assert!(scale[0] > 1e-4, "the frame must move: {scale:?}");
    let mut worst = 0.0f64;
    for (name, d) in reference {
        let n = s.nodes.iter().position(|n| &n.name == name).unwrap();
        for i in 0..6 {
            let r = d[i].as_f64().unwrap();
            let err = (sol.displacements[n][i] - r).abs() / r.abs().max(1e-3 * scale[i / 3]);
            worst = worst.max(err);
        }
    }
    // Both are direct solvers of the same Euler-Bernoulli equations, so they differ by
    // rounding only (about cond(K) times 1e-16; 8.8e-13 measured); 1e-6 leaves room for a
    // condition number up to 1e7 against the 1e-3 floor and stays far below what a wrong
    // transformation or end release would change (whole per cent).
    assert!(
        worst < 1e-6,
        "worst relative deviation from PyNite {worst:e}"
    );
}

#[test]
fn skyline_and_sparse_solvers_agree_in_any_node_order() {
    // The dense path (skyline Cholesky over a reverse Cuthill-McKee numbering) against faer's
    // sparse Cholesky with its own ordering, on the PyNite frame with its nodes listed in
    // three orders: the displacements agree to 1e-9 of the largest one (rounding only, 3e-14
    // measured; 1e-9 is the relative residual at which a solve is accepted at all).
    let (_, spec, loads) = pynite_fixture();
    let by_name = |spec: &kinematics::stiffness::spec::StructureSpec, sparse_from: usize| {
        let s = spec.build().unwrap();
        let opts = SolveOptions {
            sparse_from,
            ..SolveOptions::default()
        };
        let sol = s.solve(&spec.loads(&loads).unwrap(), &opts).unwrap();
        let mut d: Vec<(String, [f64; 6])> = s
            .nodes
            .iter()
            .zip(&sol.displacements)
            .map(|(n, x)| (n.name.clone(), std::array::from_fn(|i| x[i])))
            .collect();
        d.sort_by(|a, b| a.0.cmp(&b.0));
        (d, sol.method)
    };
    let (reference, method) = by_name(&spec, 0);
    assert!(method.starts_with("sparse cholesky"), "{method}");
    let scale = reference
        .iter()
        .flat_map(|(_, x)| x.iter())
        .fold(0.0f64, |a, v| a.max(v.abs()));
    let mut reversed = spec.clone();
    reversed.nodes.reverse();
    let mut interleaved = spec.clone();
    let n = interleaved.nodes.len();
    interleaved.nodes = (0..n)
        .map(|i| spec.nodes[(7 * i) % n].clone())
        .collect::<Vec<_>>();
    assert!(!n.is_multiple_of(7), "7 must permute the {n} nodes");
    for variant in [&spec, &reversed, &interleaved] {
        let (d, method) = by_name(variant, usize::MAX);
        assert!(method.starts_with("dense"), "{method}");
        for ((name, a), (_, b)) in d.iter().zip(&reference) {
            for i in 0..6 {
                assert!(
                    (a[i] - b[i]).abs() <= 1e-9 * scale,
                    "{name}[{i}]: {} against {}",
                    a[i],
                    b[i]
                );
            }
        }
    }
}

#[test]
#[ignore = "prints the thesis comparison for docs/stiffness.md"]
fn print_arm_comparison() {
    use kinematics::stiffness::arm::*;
    let arm = ArmStiffness::default();
    for c in load_cases() {
        let m = model_load_case(&arm, &c);
        println!(
            "case {}: measured {:.3} thesis {:.3} ours {:?}",
            c.case, c.measured_mm, c.thesis_modelled_mm, m
        );
    }
    println!("R {}", arm_residual(&arm));
    // Self-weight sag on about 1000 poses of the default workspace, for the defaults and for
    // the alternatives named in docs/stiffness.md (sensitivities, not fits).
    let grid = kinematics::paragrip::Workspace::default().grid_deg(1000);
    let st = |x: &[f64]| {
        (
            x.iter().cloned().fold(f64::INFINITY, f64::min),
            x.iter().sum::<f64>() / x.len() as f64,
            x.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        )
    };
    let mut kx5 = arm.clone();
    kx5.link4_k[0] = 1.5353e5;
    let mut d4 = arm.clone();
    d4.drive4_k = 8.4562e3;
    let heavy = with_masses_times(&arm, 2.0);
    // The end-effector's weight on the object's side of the rubber (the TCP node) instead of
    // the arm's.
    let ee_beyond_rubber = |q: &[f64]| {
        let mut pose = arm.pose(q, ArmConfig::default())?;
        for m in &mut pose.point_masses {
            if m.node == node::LINKK_END {
                m.node = node::TCP;
                m.point = pose.tcp;
            }
        }
        pose.tcp_displacement(&pose.gravity_loads(), &SolveOptions::default())
    };
    type Sag<'a> = Box<dyn Fn(&[f64]) -> Result<Vector3<f64>, StiffnessError> + 'a>;
    let variants: [(&str, Sag); 5] = [
        ("defaults", Box::new(|q| gravity_sag(&arm, q))),
        ("link 4 kx 1.5353e5", Box::new(|q| gravity_sag(&kx5, q))),
        ("drive 4 8.4562e3", Box::new(|q| gravity_sag(&d4, q))),
        ("all masses x2", Box::new(|q| gravity_sag(&heavy, q))),
        (
            "end-effector mass on the TCP node",
            Box::new(ee_beyond_rubber),
        ),
    ];
    for (name, sag) in variants {
        let (mut v, mut h, mut bad) = (Vec::new(), Vec::new(), 0);
        for q in &grid {
            match sag(&q.map(f64::to_radians)) {
                Ok(d) => {
                    v.push(-d.z * 1e3);
                    h.push(d.x.hypot(d.y) * 1e3);
                }
                Err(_) => bad += 1,
            }
        }
        println!(
            "{name}: poses {} invalid {bad}; vertical {:?}; horizontal {:?}",
            grid.len(),
            st(&v),
            st(&h)
        );
    }
    let ws = kinematics::paragrip::Workspace::default();
    let (shares, skipped) = kinematics::stiffness::analysis::arm_influence(&arm, &ws, 100, 50.0, 1);
    println!("influence (100 samples, seed 1, 50 N), skipped {skipped}: {shares:?}");
}

fn arm_residual(arm: &kinematics::stiffness::arm::ArmStiffness) -> f64 {
    use kinematics::stiffness::{analysis::load_case_residual, arm::*};
    let cases = load_cases();
    let modelled: Vec<f64> = cases
        .iter()
        .map(|c| model_load_case(arm, c).unwrap())
        .collect();
    let measured: Vec<f64> = cases.iter().map(|c| c.measured_mm).collect();
    load_case_residual(&measured, &modelled)
}

/// `arm` with every mass (the links' densities and the five point masses) times `f`.
fn with_masses_times(
    arm: &kinematics::stiffness::arm::ArmStiffness,
    f: f64,
) -> kinematics::stiffness::arm::ArmStiffness {
    let mut a = arm.clone();
    a.rho_links *= f;
    a.rho_link3 *= f;
    for m in [
        &mut a.mass_joint_a,
        &mut a.mass_joint_b,
        &mut a.mass_joint_c,
        &mut a.mass_end_effector,
        &mut a.mass_link4,
    ] {
        *m *= f;
    }
    a
}

/// Vertical sag (mm) min / mean / max and the mean horizontal sag over `grid` (degrees).
fn sag_statistics(arm: &kinematics::stiffness::arm::ArmStiffness, grid: &[[f64; 3]]) -> [f64; 4] {
    let (mut lo, mut sum, mut hi, mut h) = (f64::INFINITY, 0.0, 0.0f64, 0.0);
    for q in grid {
        let d = kinematics::stiffness::arm::gravity_sag(arm, &q.map(f64::to_radians)).unwrap();
        // Gravity points down and K is positive definite, so the weights do positive work
        // (f^T K^-1 f > 0): the arm sinks, and the TCP at the end of every lever with it.
        assert!(
            d.z < 0.0,
            "pose {q:?}: the arm rises under its weight ({d})"
        );
        let v = -d.z * 1e3;
        lo = lo.min(v);
        hi = hi.max(v);
        sum += v;
        h += d.x.hypot(d.y) * 1e3;
    }
    let n = grid.len() as f64;
    [lo, sum / n, hi, h / n]
}

/// Cases 7 and 8 of Table 9-6, and the self-weight sag against section 5.5 by the two
/// explanations docs/stiffness.md gives for its gap ("Why the sag is smaller than the
/// thesis'"), each within the issue's 25 % of the thesis' figures.
#[test]
fn load_cases_7_8_and_the_sag_gap_as_docs_stiffness_explains_it() {
    use kinematics::stiffness::arm::*;
    let arm = ArmStiffness::default();
    // Cases 7 and 8: the same pose under opposite loads, so opposite displacements up to the
    // rounding over the load iterations (the bearing curves are read at each load); case 8
    // lies within eq. 5.55's 0.03 mm band of measurement accuracy around its 1.00 mm.
    let cases = load_cases();
    let m7 = model_load_case(&arm, &cases[6]).unwrap();
    let m8 = model_load_case(&arm, &cases[7]).unwrap();
    assert!((m7 + m8).abs() < 1e-9, "{m7} {m8}");
    assert!((m8 - cases[7].measured_mm).abs() <= 0.03, "{m8}");
    // Self-weight sag, section 5.5: vertical 0.15 / 0.63 / 1.28 mm (min / mean / max),
    // horizontal mean 0.25 mm. 280 poses here (`grid_deg(200)`); the 1,100 poses of the
    // docs' table (`sag_sensitivity`) give the same verdicts (defaults 0.105 / 0.216 /
    // 0.404 mm there, 0.106 / 0.219 / 0.404 mm here).
    let grid = kinematics::paragrip::Workspace::default().grid_deg(200);
    let within_25_percent = |ours: f64, thesis: f64| (ours - thesis).abs() <= 0.25 * thesis;
    let [_, mean_v, _, mean_h] = sag_statistics(&arm, &grid);
    eprintln!("defaults: vertical mean {mean_v:.4} mm, horizontal mean {mean_h:.4} mm");
    // Section 5.5: the horizontal sag is lower than the vertical one on average (0.25
    // against 0.63 mm).
    assert!(
        mean_h < mean_v,
        "horizontal {mean_h} vs vertical {mean_v} mm"
    );
    // The masses (the thesis gives none; ours are estimates): the sag is about linear in
    // them, and three times ours give the thesis' mean (docs: 0.618 mm on 1,100 poses).
    let [lo, mean, hi, _] = sag_statistics(&with_masses_times(&arm, 3.0), &grid);
    eprintln!("all masses x3: vertical {lo:.4} / {mean:.4} / {hi:.4} mm");
    assert!(within_25_percent(mean, 0.63), "masses x3: mean {mean} mm");
    // Link 4's kx read literally (Table 9-4 prints "15353 105"): the thesis' minimum and
    // maximum (docs: 0.157 / 1.257 mm on 1,100 poses).
    let mut literal = arm.clone();
    literal.link4_k[0] = 1.5353e5;
    let [lo, mean, hi, _] = sag_statistics(&literal, &grid);
    eprintln!("link 4 kx 1.5353e5: vertical {lo:.4} / {mean:.4} / {hi:.4} mm");
    assert!(
        within_25_percent(lo, 0.15),
        "link 4 kx literal: min {lo} mm"
    );
    assert!(
        within_25_percent(hi, 1.28),
        "link 4 kx literal: max {hi} mm"
    );
}

/// Section 5.4.3: "the influence of the second kinematic chain with links 3 and 4 and joints
/// B0, B and C is low for the single arm": eq. 5.57 with the second chain alone compliant
/// against the main chain (links 1 and 2, joints A0 and A) alone compliant, averaged over
/// the samples of `paracal stiffness influence` (100 poses and force directions, seed 1,
/// 50 N).
#[test]
fn the_second_chain_influences_the_single_arm_less_than_the_main_chain() {
    use kinematics::stiffness::analysis::*;
    use kinematics::stiffness::arm::*;
    use rand::SeedableRng;
    let arm = ArmStiffness::default();
    let ws = kinematics::paragrip::Workspace::default();
    let chain = |s: &Structure, names: &[&str], name: &str| ComponentGroup {
        name: name.into(),
        parts: s
            .members
            .iter()
            .enumerate()
            .filter(|(_, m)| names.contains(&m.name.as_str()))
            .map(|(i, _)| (i, [true; 6]))
            .collect(),
    };
    let main = [
        "link 1",
        "link 2",
        "joint A0 bearing 1",
        "joint A0 bearing 2",
        "joint A bearing 1",
        "joint A bearing 2",
    ];
    let second = [
        "link 3",
        "link 4",
        "joint B0 bearing 1",
        "joint B0 bearing 2",
        "joint B",
        "joint C",
    ];
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let poses = ws.random_deg(100, 1);
    let (mut sum, mut second_above) = ([0.0; 2], 0);
    for q in &poses {
        let dir = random_direction(&mut rng);
        let pose = arm
            .pose(&q.map(f64::to_radians), ArmConfig::default())
            .unwrap();
        let s = &pose.structure;
        let groups = [chain(s, &main, "main"), chain(s, &second, "second")];
        assert_eq!(
            [groups[0].parts.len(), groups[1].parts.len()],
            [main.len(), second.len()],
            "a member was renamed"
        );
        let load = [NodeLoad {
            node: node::TCP,
            force: dir * 50.0,
            moment: Vector3::zeros(),
            point: Some(pose.tcp),
        }];
        let r = influence(
            s,
            &load,
            node::TCP,
            &pose.tcp,
            &groups,
            &SolveOptions::default(),
        )
        .unwrap();
        sum[0] += r[0];
        sum[1] += r[1];
        second_above += usize::from(r[1] >= r[0]);
    }
    let n = poses.len() as f64;
    let (main_mean, second_mean) = (sum[0] / n, sum[1] / n);
    eprintln!(
        "eq. 5.57 mean: main chain {main_mean:.4}, second chain {second_mean:.4}; the second \
         at or above the main in {second_above} of {} samples",
        poses.len()
    );
    assert!(second_mean < main_mean, "{second_mean} vs {main_mean}");
}

/// Table 9-6's measured displacements against this model, with the agreement the thesis'
/// own model reaches against its verification measurements as the bound (Table 5-2: the
/// norm of the deviation 0.13 mm on average and 0.22 mm at most). In sample: Table 9-4's
/// garbled exponents were derived from these cases (`stiffness::analysis`), so this protects
/// that derivation and the Table 9-4 reading, not the model's truth out of sample (the gravity
/// sag and Table 9-7 are the out-of-sample figures, docs/stiffness.md). The reading before the
/// derivation would fail it (docs/stiffness.md, column "ours before": case 5 at 3.083
/// against the measured 2.82 mm).
#[test]
fn table_9_6_agrees_with_the_measurements_as_the_thesis_model_agrees_with_its_own() {
    use kinematics::stiffness::arm::*;
    let arm = ArmStiffness::default();
    let cases = load_cases();
    let deviations: Vec<f64> = cases
        .iter()
        .map(|c| (model_load_case(&arm, c).unwrap() - c.measured_mm).abs())
        .collect();
    let mean = deviations.iter().sum::<f64>() / deviations.len() as f64;
    let max = deviations.iter().cloned().fold(0.0, f64::max);
    assert!(mean <= 0.13, "mean deviation {mean:.3} mm: {deviations:?}");
    assert!(max <= 0.22, "largest deviation {max:.3} mm: {deviations:?}");
    // On these cases the thesis' model does better than Table 5-2: Table 9-6 prints its
    // absolute deviations, mean 0.030 mm and largest 0.066 mm. This model is held to that
    // too (in sample as above; 0.022 and 0.065 mm on 2026-12-24).
    assert!(mean <= 0.030, "mean deviation {mean:.3} mm: {deviations:?}");
    assert!(
        max <= 0.066,
        "largest deviation {max:.3} mm: {deviations:?}"
    );
    // A check of the transcription: the measured and modelled columns as transcribed give
    // Table 9-6's printed deviation column to the rounding of the measured values (printed
    // to 0.01 mm, so up to 0.005 mm off the means the thesis subtracted).
    let printed = [0.030, 0.023, 0.022, 0.030, 0.045, 0.066, 0.001, 0.016];
    for (c, want) in cases.iter().zip(printed) {
        let theirs = (c.thesis_modelled_mm - c.measured_mm).abs();
        assert!(
            (theirs - want).abs() <= 0.005 + 1e-12,
            "case {}: {theirs:.3} against the printed {want}",
            c.case
        );
    }
}

#[test]
fn stiffness_identification_lowers_the_residual() {
    use kinematics::stiffness::analysis::*;
    use kinematics::stiffness::arm::*;
    // From drive 4 and D0's main axis at the first implementation's exponents (10^3).
    let start = ArmStiffness {
        drive4_k: 8.4562e3,
        d0_krz: 7.6735e3,
        ..Default::default()
    };
    let r0 = arm_residual(&start);
    // 100 iterations: Nelder-Mead stops on its own before (about 50, by its spread
    // tolerance), so the decades below are the fit's, not those of a vertex on its way.
    let fit = identify_arm_stiffness(
        &start,
        &[ArmParam::Drive4, ArmParam::D0Main],
        &load_cases(),
        100,
    )
    .unwrap();
    eprintln!(
        "R {r0:.4} -> {:.4} in {} iterations: drive 4 {:.4e}, D0 main {:.4e} N m/rad",
        fit.residual, fit.iterations, fit.arm.drive4_k, fit.arm.d0_krz
    );
    assert!(fit.iterations < 100, "not converged");
    // The start is a vertex of the first simplex, and Nelder-Mead's best vertex never gets
    // worse.
    assert!(fit.residual <= r0, "R {r0} -> {}", fit.residual);
    // The same R of the same arm evaluated again: equal up to the rounding of eight solves
    // and a sum of order 1 (1e-12 is ten thousand times f64's 1e-16 per term).
    assert!((arm_residual(&fit.arm) - fit.residual).abs() < 1e-12);
    // The fit lands in the decades the exponent derivation names (docs/stiffness.md):
    // drive 4 at 10^4 (cases 3, 4), D0's main axis at 10^4 or above (10^2 fails cases 7
    // and 8, 10^3 needs a rigid gripper).
    assert!(
        (1e4..1e5).contains(&fit.arm.drive4_k),
        "drive 4 {}",
        fit.arm.drive4_k
    );
    assert!(fit.arm.d0_krz >= 1e4, "D0 main {}", fit.arm.d0_krz);
}

#[test]
fn influence_of_a_single_compliant_component() {
    use kinematics::stiffness::analysis::*;
    use kinematics::stiffness::arm::*;
    // Eq. 5.57 on one arm pose: each of the five groups of Figure 5-23 alone compliant.
    let arm = ArmStiffness::default();
    let q = [0.0, 90f64.to_radians(), 0.0];
    let pose = arm.pose(&q, ArmConfig::default()).unwrap();
    let mut groups = arm_groups(&pose.structure);
    // And all five at once: they cover every compliant direction of the arm (drive D0's
    // main axis and tilts, link 5's kx and kz, everything else whole), so with all of them
    // compliant nothing is made rigid and eq. 5.57 gives exactly 1.
    let all = ComponentGroup {
        name: "all".into(),
        parts: groups.iter().flat_map(|g| g.parts.clone()).collect(),
    };
    groups.push(all);
    let load = [NodeLoad {
        node: node::TCP,
        force: Vector3::new(0.0, 0.0, -20.0),
        moment: Vector3::zeros(),
        point: Some(pose.tcp),
    }];
    let r = influence(
        &pose.structure,
        &load,
        node::TCP,
        &pose.tcp,
        &groups,
        &SolveOptions::default(),
    )
    .unwrap();
    assert_eq!(r.len(), 6);
    assert!((r[5] - 1.0).abs() < 1e-12, "{r:?}");
    // Each group alone moves the TCP (each lies in the series path from the base to the TCP
    // for this load, none bypassed by a rigid parallel path), and less than the whole arm
    // (the rest made rigid, the load does less work). No bound holds for their sum in
    // general: parallel paths give 0 (`influence_of_a_structure_of_ones_own`).
    assert!(r[..5].iter().all(|&x| x > 0.0 && x < 1.0), "{r:?}");
}

#[test]
fn with_gravity_model_adds_the_sag() {
    use kinematics::model::{Model, Observation};
    use kinematics::stiffness::arm::{gravity_sag, ArmStiffness};
    use kinematics::stiffness::level3::WithGravity;
    let m = WithGravity::new(
        Box::new(kinematics::paragrip::HybridModel::new()),
        ArmStiffness::default(),
    );
    let base = kinematics::paragrip::HybridModel::new();
    assert_eq!(m.name(), base.name());
    let p = vec![0.0; base.parameters().len()];
    let obs = Observation::from_joints(vec![0.2, 1.7, 0.1]);
    let sag = gravity_sag(&ArmStiffness::default(), &obs.joints).unwrap();
    // Only needs to be non-trivial, so that the sum below tests something.
    // (1e-9 m, a nanometre: the sag here is about 1e-4 m.)
    assert!(sag.norm() > 1e-9);
    // position = base + sag is one addition per coordinate on values below 1 m: rounding
    // of a few 1e-16 m, so 1e-15 m leaves some room and catches any real difference.
    assert!((m.position(&p, &obs) - base.position(&p, &obs) - sag).norm() < 1e-15);
    let (v, j) = m.position_jacobian(&p, &obs, &[0, 3]);
    let (vb, jb) = base.position_jacobian(&p, &obs, &[0, 3]);
    assert!((v - vb - sag).norm() < 1e-15 && (j - jb).norm() == 0.0);
}

/// A controlled round trip: the truth sags by the very `ArmStiffness` model level 3 adds, so
/// level 3 on that campaign must do what level 2 does on the same campaign without the sag.
/// The check with a sag level 3 did not make is in `unseen.rs`
/// (`level_3_and_the_gravity_effect_on_a_sag_the_stiffness_model_did_not_make`).
#[test]
fn level_3_round_trip_matches_level_2_on_the_campaign_without_the_sag() {
    use kinematics::dataset::arm_data;
    use kinematics::identify::{identify, IdentifyOptions};
    use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
    use kinematics::stiffness::arm::{gravity_sag, ArmStiffness};
    use kinematics::stiffness::level3::WithGravity;
    use kinematics::{Model, ParameterSet};
    let hybrid = kinematics::model_by_name("hybrid").unwrap();
    let truth = thesis_arm1("hybrid", hybrid.parameters()).unwrap();
    let sagging = WithGravity::new(
        kinematics::model_by_name("hybrid").unwrap(),
        ArmStiffness::default(),
    );
    let fit_ap = |model: &dyn Model, c: &kinematics::campaign::Campaign| {
        let d = arm_data(c, None, model).unwrap();
        let id = identify(
            model,
            &ParameterSet::nominal(model.parameters()),
            &d.identification,
            &IdentifyOptions::default(),
        )
        .unwrap();
        kinematics::accuracy::reference_accuracy(model, &id.params.si(), &d.reference).ap_mean_mm
    };
    for seed in 0..3 {
        let spec = SimulationSpec::paragrip(
            kinematics::paragrip::boundary_poses_deg(15)
                .iter()
                .map(|q| q.to_vec())
                .collect(),
            seed,
        );
        // `simulate` draws the same noise for any truth (the truth is only evaluated, it
        // takes no draws), so the two campaigns differ by the sag at the actual joints alone.
        let sag_campaign = simulate(&sagging, &truth.si(), &spec).unwrap();
        let flat_campaign = simulate(hybrid.as_ref(), &truth.si(), &spec).unwrap();
        // Level 3 adds the sag at the encoder readings instead: on the sagging campaign it is
        // level 2 on the flat one with each row moved by delta = sag(reading) - sag(actual)
        // (about the sag's slope, 0.012 mm/deg, times the encoder noise, 0.003 deg, Table
        // 6-1). Its largest norm, and its 2-norm over the identification rows:
        let (mut delta_max, mut delta_id_sq, mut n_id) = (0.0f64, 0.0, 0);
        for (a, b) in sag_campaign.rows.iter().zip(&flat_campaign.rows) {
            assert_eq!(a.joints_deg, b.joints_deg, "the noise draws differ");
            let q: Vec<f64> = a.joints_deg.iter().map(|v| v.to_radians()).collect();
            let at_reading = gravity_sag(&ArmStiffness::default(), &q).unwrap() * 1e3;
            let at_actual = Vector3::from(a.position_mm) - Vector3::from(b.position_mm);
            let delta = (at_reading - at_actual).norm();
            delta_max = delta_max.max(delta);
            if a.role == kinematics::campaign::Role::Identification {
                delta_id_sq += delta * delta;
                n_id += 1;
            }
        }
        let level2_flat = fit_ap(hybrid.as_ref(), &flat_campaign);
        let level3 = fit_ap(&sagging, &sag_campaign);
        let level2 = fit_ap(hybrid.as_ref(), &sag_campaign);
        // A reference pose's AP moves by its own rows' delta (at most delta_max) plus the
        // change of the fit's prediction there. The fit projects the data, so that change is
        // at most sqrt(leverage) times the 2-norm of delta over the identification rows, and
        // the five reference poses lie inside the boundary design, so their leverage is below
        // 1 (assumed, not computed).
        let bound = delta_max + delta_id_sq.sqrt();
        eprintln!(
            "seed {seed}: reference AP mean: level 2 on the flat campaign {level2_flat:.6} mm, \
             level 3 {level3:.6} mm, level 2 {level2:.6} mm on the sagging one; |level 3 - \
             level 2 flat| {:.2e} mm, bound {bound:.2e} mm (delta max {delta_max:.2e} mm, \
             {n_id} identification rows)",
            (level3 - level2_flat).abs()
        );
        assert!(
            (level3 - level2_flat).abs() <= bound,
            "seed {seed}: level 3 {level3} vs level 2 on the flat campaign {level2_flat}"
        );
        assert!(
            level3 < level2,
            "seed {seed}: level 3 {level3} vs level 2 {level2}"
        );
    }
}

#[test]
fn a_level_3_calibration_file_keeps_its_gravity_sag() {
    use kinematics::identify::IdentifyOptions;
    use kinematics::report::{parameters_from_file, CalibrationFile};
    use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
    use kinematics::workflow::{
        evaluate_campaign, identify_campaign, model_at_level, model_from_calibration,
    };
    use kinematics::ParameterSet;
    let hybrid = || kinematics::model_by_name("hybrid").unwrap();
    let sagging = model_at_level(hybrid(), 3).unwrap();
    let truth = thesis_arm1("hybrid", hybrid().parameters()).unwrap();
    let spec = SimulationSpec::paragrip(
        kinematics::paragrip::boundary_poses_deg(15)
            .iter()
            .map(|q| q.to_vec())
            .collect(),
        4,
    );
    let c = simulate(sagging.as_ref(), &truth.si(), &spec).unwrap();
    let start = ParameterSet::nominal(sagging.parameters());
    let mut report = identify_campaign(
        sagging.as_ref(),
        &start,
        &c,
        None,
        &IdentifyOptions::default(),
    )
    .unwrap();
    report.level = 3;
    // The identify JSON is itself a calibration file; rebuilt from it, the model sags again
    // and reproduces the identification's errors.
    let file: CalibrationFile =
        serde_json::from_str(&serde_json::to_string(&report).unwrap()).unwrap();
    assert_eq!(file.level, Some(3));
    let evaluate = |file: &CalibrationFile| {
        let model = model_from_calibration(file).unwrap();
        let p = parameters_from_file(model.parameters(), &file.parameters).unwrap();
        evaluate_campaign(model.as_ref(), &p, &c, None).unwrap()
    };
    let again = evaluate(&file);
    // The same model and parameters again (JSON reads every f64 back exactly), so the same
    // errors (bit for bit today); 1e-9, the solver's accepted relative residual, allows
    // another order of the sums, far below what a lost sag would change (see below).
    approx::assert_relative_eq!(
        again.identification.mean_mm,
        report.identification.mean_mm,
        max_relative = 1e-9
    );
    // Read as level 2, the same parameters miss the sag: each identification row's error
    // is level 3's minus the sag at its joints, so by the triangle inequality the mean
    // error is at least the mean sag less level 3's mean error. The sag is 0.103 mm or more
    // over the map (docs/stiffness.md) against noise-level errors (CMM 0.02 mm per axis),
    // so this bound lies above level 3's error.
    let samples = kinematics::dataset::arm_data(&c, None, sagging.as_ref())
        .unwrap()
        .identification;
    let mean_sag_mm = samples
        .iter()
        .map(|s| {
            kinematics::stiffness::arm::gravity_sag(&Default::default(), &s.obs.joints)
                .unwrap()
                .norm()
        })
        .sum::<f64>()
        / samples.len() as f64
        * 1e3;
    let flat = CalibrationFile {
        level: Some(2),
        ..file.clone()
    };
    let (flat_mm, level3_mm) = (
        evaluate(&flat).identification.mean_mm,
        report.identification.mean_mm,
    );
    eprintln!(
        "identification mean error: level 3 {level3_mm:.4} mm (rebuilt from the file: {:.1e} \
         relative off), read as level 2 {flat_mm:.4} mm; mean sag {mean_sag_mm:.4} mm",
        (again.identification.mean_mm / level3_mm - 1.0).abs()
    );
    assert!(
        mean_sag_mm > 2.0 * level3_mm,
        "{mean_sag_mm} vs {level3_mm}"
    );
    assert!(
        flat_mm >= mean_sag_mm - level3_mm,
        "{flat_mm} vs {mean_sag_mm} - {level3_mm}"
    );
    // Level 3 exists for the PARAGRIP arm only, and levels are 2 or 3.
    let ur5 = kinematics::model_by_name("ur5").unwrap();
    assert!(model_at_level(ur5, 3)
        .err()
        .unwrap()
        .contains("PARAGRIP arm only"));
    assert!(model_at_level(hybrid(), 4)
        .err()
        .unwrap()
        .contains("2 (kinematic"));
}

#[test]
fn arm_results_equal_the_stored_values_of_the_first_implementation() {
    use kinematics::stiffness::arm::*;
    // Regenerated for the new defaults of the Table 9-4 derivation (drive 4 and D0's main
    // axis at 10^4, the identified gripper, the end-effector's mass on the arm's side of the
    // rubber) with the solver of commit f243a3c, printed with `{:e}` (shortest round-trip
    // digits); that solver reproduced the first implementation's values (commit d4a6ca3) to
    // the bit. Today's assembly in independent DOFs (member maps through the reduction) adds
    // the same terms in another order, so results differ by rounding only, well inside the
    // 1e-9 relative allowed here (the solver's accepted relative residual). A deliberate
    // change of the defaults regenerates these values; only a change that should not move
    // them must leave them.
    let sags: [([f64; 3], [f64; 3]); 6] = [
        (
            [10.0, 100.0, 10.0],
            [
                -1.1320999591118115e-7,
                1.3946611705767231e-5,
                -1.5724394049092936e-4,
            ],
        ),
        (
            [0.0, 90.0, 0.0],
            [
                4.267162577309539e-5,
                1.7906099765097656e-5,
                -1.6769039428836733e-4,
            ],
        ),
        (
            [-45.0, 145.0, 40.0],
            [
                -9.337854231266361e-5,
                6.948468685658729e-5,
                -2.8332548091657443e-4,
            ],
        ),
        (
            [30.0, 62.0, -18.0],
            [
                9.882538781269822e-5,
                1.0213640180936627e-4,
                -2.753818851772072e-4,
            ],
        ),
        (
            [-20.0, 120.0, 30.0],
            [
                -7.22506650051209e-5,
                3.100948219320732e-5,
                -1.7604001042973845e-4,
            ],
        ),
        (
            [50.0, 80.0, 39.0],
            [
                7.345239972765512e-5,
                2.1506082815532155e-4,
                -1.7055940233875411e-4,
            ],
        ),
    ];
    let arm = ArmStiffness::default();
    for (q, want) in sags {
        let got = gravity_sag(&arm, &q.map(f64::to_radians)).unwrap();
        let scale = Vector3::from(want).norm();
        for i in 0..3 {
            assert!(
                (got[i] - want[i]).abs() <= 1e-9 * scale,
                "pose {q:?} axis {i}: {:e} vs stored {:e}",
                got[i],
                want[i]
            );
        }
    }
    let cases: [f64; 8] = [
        -1.8347413523223628e0,
        -2.3617917074174106e0,
        1.1137596868846134e-1,
        1.537776456604902e-1,
        2.8200413425266717e0,
        9.010698148558741e-1,
        -9.901513933753029e-1,
        9.901513933753066e-1,
    ];
    for (c, want) in load_cases().iter().zip(cases) {
        let got = model_load_case(&arm, c).unwrap();
        assert!(
            (got - want).abs() <= 1e-9 * want.abs(),
            "load case {}: {got:e} vs stored {want:e}",
            c.case
        );
    }
}

/// The gravity map on a joint grid at one phi0 (grid values over phi1 and phi4).
fn sag_map_at(phi0: f64, grid: usize) -> kinematics::stiffness::studies::GravityMapReport {
    use kinematics::runner::Sequential;
    use kinematics::stiffness::studies::*;
    let mut req = GravityMapRequest {
        grid,
        ..Default::default()
    };
    req.workspace.phi0_deg = [phi0, phi0];
    gravity_map(
        &kinematics::stiffness::arm::ArmStiffness::default(),
        &req,
        &Sequential,
        &no_progress,
    )
    .unwrap()
}

/// Largest change of the sag (mm) between grid neighbours (one step in phi1 or phi4).
fn largest_neighbour_step(m: &kinematics::stiffness::studies::GravityMapReport) -> f64 {
    use std::collections::HashMap;
    let ws = m.workspace;
    let step = |r: [f64; 2]| (r[1] - r[0]) / (m.grid - 1) as f64;
    let (s1, s4) = (step(ws.phi1_deg), step(ws.phi4_deg));
    let key = |q: &[f64; 3]| {
        (
            ((q[1] - ws.phi1_deg[0]) / s1).round() as i64,
            ((q[2] - ws.phi4_deg[0]) / s4).round() as i64,
        )
    };
    let by: HashMap<(i64, i64), Vector3<f64>> = m
        .poses
        .iter()
        .map(|p| (key(&p.joints_deg), Vector3::from(p.sag_mm.unwrap())))
        .collect();
    let mut worst: f64 = 0.0;
    let mut pairs = 0;
    for (&(i, k), s) in &by {
        for n in [(i + 1, k), (i, k + 1)] {
            if let Some(t) = by.get(&n) {
                worst = worst.max((s - t).norm());
                pairs += 1;
            }
        }
    }
    // A guard that the maximum is over a real neighbourhood: the grids used have 114 and
    // 454 neighbour pairs; 20 is far below either and more than a handful of poses.
    assert!(pairs > 20, "only {pairs} neighbour pairs");
    worst
}

#[test]
fn gravity_map_is_continuous_over_the_workspace() {
    // Every pose of the map is valid, and halving the grid step halves the largest change
    // between neighbours (a jump, e.g. a different branch or a pinned mode, would not shrink):
    // the map is continuous. The coarse grid's poses are the fine grid's even ones (9 and
    // 17 values over the same ranges, the same spread limit), and the midpoint of two coarse
    // neighbours is a fine pose (the spread limit is convex), so the triangle inequality
    // gives a <= 2 b. A map linear over the coarse step reaches 2; with a jump both steps
    // keep its height, and a / b tends to 1: 1.5 lies halfway.
    let coarse = sag_map_at(20.0, 9);
    let fine = sag_map_at(20.0, 17);
    assert_eq!(coarse.invalid_poses + fine.invalid_poses, 0);
    assert!(coarse
        .poses
        .iter()
        .all(|p| fine.poses.iter().any(|f| f.joints_deg == p.joints_deg)));
    let (a, b) = (
        largest_neighbour_step(&coarse),
        largest_neighbour_step(&fine),
    );
    eprintln!("largest neighbour change {a:.4} mm (step 11.25 deg) vs {b:.4} mm (5.6 deg)");
    assert!(
        a / b > 1.5 && a <= 2.0 * b * (1.0 + 1e-12),
        "largest neighbour change {a:.4} mm (step 11.25 deg) vs {b:.4} mm (5.6 deg)"
    );
}

#[test]
fn gravity_sag_is_symmetric_under_the_mirror_pose() {
    use kinematics::stiffness::arm::{gravity_sag, ArmStiffness};
    // Gravity is along the main axis, so turning phi0 turns the sag with the arm exactly. The
    // arm is not mirror-symmetric about its own plane (link 1 lies at y = +60.75 mm, links 3
    // and 4 at -32.25 mm, Table 9-4), so under phi0 -> -phi0 the components in the arm's
    // plane (radial, vertical) and the horizontal magnitude are mirrored exactly, while the
    // small out-of-plane component keeps its sign in the arm's frame instead of flipping.
    let arm = ArmStiffness::default();
    let in_arm_frame = |phi0: f64, s: Vector3<f64>| {
        let (sn, c) = phi0.to_radians().sin_cos();
        Vector3::new(c * s.x + sn * s.y, -sn * s.x + c * s.y, s.z)
    };
    let mut out_of_plane: f64 = 0.0;
    for (p0, p1, p4) in [
        (35.0, 100.0, 10.0),
        (12.5, 140.0, 40.0),
        (48.0, 70.0, -15.0),
    ] {
        let a = gravity_sag(&arm, &[p0, p1, p4].map(f64::to_radians)).unwrap();
        let b = gravity_sag(&arm, &[-p0, p1, p4].map(f64::to_radians)).unwrap();
        let (la, lb) = (in_arm_frame(p0, a), in_arm_frame(-p0, b));
        // Rounding only: the two poses' sines and cosines differ in their last bits, and the
        // solve carries that on (1e-12 relative measured). 1e-10 lies between that and any
        // real asymmetry (the out-of-plane component is 4 to 12 % of the sag).
        let tol = 1e-10 * a.norm();
        assert!((la - lb).norm() < tol, "{la} vs {lb}");
        assert!((a.z - b.z).abs() < tol);
        assert!((a.x.hypot(a.y) - b.x.hypot(b.y)).abs() < tol);
        // The mirror image of a (y -> -y) is b up to twice the out-of-plane component.
        let mirrored = Vector3::new(a.x, -a.y, a.z);
        let t = la.y;
        let e_t = Vector3::new(-(-p0).to_radians().sin(), (-p0).to_radians().cos(), 0.0);
        assert!(
            (mirrored + 2.0 * t * e_t - b).norm() < tol,
            "{mirrored} {b}"
        );
        out_of_plane = out_of_plane.max(t.abs() / a.norm());
    }
    // The asymmetry is real: seven orders of magnitude above the rounding the mirror checks
    // allow (1e-10), not a rounding artefact (4 to 12 % of the sag at these poses).
    assert!(out_of_plane > 1e-3, "{out_of_plane}");
}

#[test]
fn gravity_map_statistics_mirror_in_phi0() {
    use kinematics::runner::Sequential;
    use kinematics::stiffness::studies::*;
    // A phi0 range symmetric about 0: the vertical and horizontal sags of pose (phi0, ..) and
    // (-phi0, ..) are equal, so the map's poses pair up.
    let req = GravityMapRequest {
        grid: 5,
        ..Default::default()
    };
    let m = gravity_map(
        &kinematics::stiffness::arm::ArmStiffness::default(),
        &req,
        &Sequential,
        &no_progress,
    )
    .unwrap();
    assert_eq!(m.invalid_poses, 0);
    for p in &m.poses {
        let q = p.joints_deg;
        let twin = m
            .poses
            .iter()
            .find(|o| o.joints_deg == [-q[0], q[1], q[2]])
            .unwrap();
        let (v, w) = (p.vertical_mm.unwrap(), twin.vertical_mm.unwrap());
        // Rounding only, as in `gravity_sag_is_symmetric_under_the_mirror_pose` (2e-12
        // measured); the horizontal sag is measured against the vertical one, as it can be
        // small.
        assert!((v - w).abs() < 1e-10 * v, "{q:?}: {v} vs {w}");
        let (h, g) = (p.horizontal_mm.unwrap(), twin.horizontal_mm.unwrap());
        // The horizontal sag is the norm of two components that each carry the vertical's
        // rounding (1e-10 of it, above) and one of them changes sign: 1e-9 allows for that
        // cancellation where the horizontal sag is a small difference.
        assert!((h - g).abs() < 1e-9 * v, "{q:?}");
        // TCP positions mirror in y (the same cosine, a sine of opposite sign: exact here,
        // 1e-9 mm allows rounding).
        assert!((p.tcp_mm[1] + twin.tcp_mm[1]).abs() < 1e-9);
    }
}

/// The exponents of `a` for `values` (the power of ten of each value).
fn exponents_of(
    a: &kinematics::stiffness::arm::ArmStiffness,
    values: &[kinematics::stiffness::analysis::GarbledValue],
) -> Vec<i32> {
    values.iter().map(|v| v.exponent(a)).collect()
}

#[test]
fn garbled_exponents_follow_from_the_load_cases() {
    use kinematics::stiffness::analysis::*;
    use kinematics::stiffness::arm::*;
    let arm = ArmStiffness::default();
    let three = [
        GarbledValue::D0Main,
        GarbledValue::Link5,
        GarbledValue::Drive4,
    ];
    // The defaults keep the printed mantissas.
    for v in GarbledValue::ALL {
        let m = v.get(&arm) / 10f64.powi(v.exponent(&arm));
        assert!((m - v.mantissa()).abs() < 1e-12, "{}: {m}", v.name());
    }
    // Cases 1-4 load neither link 3 nor the gripper, so they rank link 5 and drive 4 without
    // any assumed value of the gripper: 10^6 and 10^4. D0's main axis enters only case 2 and
    // stays within its 0.03 mm threshold for 10^4 to 10^6 (R equal to 1e-5).
    let cases = load_cases();
    let r = rank_exponents(&arm, &three, &cases[..4], &[], 0).unwrap();
    // The table of docs/stiffness.md (`-- --nocapture`): R over cases 1-4 by the exponents of
    // link 5 (rows) and drive 4 (columns), D0's main axis at 10^4.
    for e5 in GarbledValue::Link5.exponents() {
        let row: Vec<String> = GarbledValue::Drive4
            .exponents()
            .map(|e4| {
                let f = r.iter().find(|f| f.exponents == [4, e5, e4]).unwrap();
                format!("{:.3}", f.residual)
            })
            .collect();
        println!("link 5 10^{e5}: {}", row.join(" "));
    }
    assert_eq!(r[0].exponents[1..], [6, 4], "{:?}", r[0]);
    let ours = r
        .iter()
        .find(|f| f.exponents == exponents_of(&arm, &three))
        .unwrap();
    // Ours and the best differ at most in D0's main axis, which of cases 1-4 only case 2
    // sees; with case 2 inside eq. 5.55's 0.03 mm band for both, its deviation is 0.05 times
    // at most 0.03 mm, and R (a 2-norm of the deviations) differs by at most that.
    let case2_off = |f: &ExponentFit| (f.modelled_mm[1] - cases[1].measured_mm).abs();
    assert!(case2_off(ours) <= 0.03 && case2_off(&r[0]) <= 0.03);
    assert!(
        ours.residual - r[0].residual <= 0.05 * 0.03,
        "{ours:?} {:?}",
        r[0]
    );
    // 10^2 and 10^3 move case 2 out of that band, so they fit worse.
    for e in [2, 3] {
        let f = r.iter().find(|f| f.exponents == [e, 6, 4]).unwrap();
        assert!(case2_off(f) > 0.03, "D0 main 10^{e}: {f:?}");
        assert!(f.residual > r[0].residual, "D0 main 10^{e}: {f:?}");
    }
    // All eight cases with the default (identified) gripper: the defaults are the best
    // combination, so deriving the exponents again from them gives them back.
    let r = rank_exponents(&arm, &three, &cases, &[], 0).unwrap();
    assert_eq!(r[0].exponents, exponents_of(&arm, &three), "{:?}", r[0]);
    // The same arm's R computed by the ranking and directly: rounding only (as above).
    assert!((r[0].residual - arm_residual(&arm)).abs() < 1e-12);
    // Link 4's kx and ky: no load case loads them (phi4 = 0, link 3 a two-force member
    // perpendicular to link 4), so R is the same for every exponent and they stay assumed.
    let r = rank_exponents(
        &arm,
        &[GarbledValue::Link4Kx, GarbledValue::Link4Ky],
        &cases,
        &[],
        0,
    )
    .unwrap();
    assert_eq!(r.len(), 25);
    let spread = r[r.len() - 1].residual - r[0].residual;
    // Unloaded values change the solves only by rounding of the reduced matrix, whose
    // stiffnesses span 1e3 to 1e10: relative 1e-16 times that conditioning is about 1e-9
    // of R's order 1, so 1e-9 is the rounding bound, and a loaded value moves R by 1e-3
    // or more (the table of docs/stiffness.md).
    assert!(spread < 1e-9, "link 4 changes R by {spread}");
    // The other reading of the rigid connection (link 5 bridged too) fits worse: it changes
    // only the cases with D0 fixed (1 and 3 of these four), and moves both further from the
    // measurement (docs: R 0.965 against 0.366; its deviations of 0.146 and 0.129 mm stay
    // within Table 5-2's 0.22 mm, so no sourced factor separates the two).
    let other = load_cases_read_as(FixationReading::DriveD0AndLink5);
    let r_other = rank_exponents(&arm, &three, &other[..4], &[], 0).unwrap();
    let r_ours = rank_exponents(&arm, &three, &cases[..4], &[], 0).unwrap();
    assert!(
        r_other[0].residual > r_ours[0].residual,
        "{:?} vs {:?}",
        r_other[0],
        r_ours[0]
    );
    let off = |f: &ExponentFit, i: usize| (f.modelled_mm[i] - cases[i].measured_mm).abs();
    let mut compared = 0;
    for (i, case) in cases.iter().enumerate().take(4) {
        if case.config.d0_fixed {
            assert!(off(&r_other[0], i) > off(&r_ours[0], i), "case {}", i + 1);
            compared += 1;
        } else if r_other[0].exponents == r_ours[0].exponents {
            assert_eq!(r_other[0].modelled_mm[i], r_ours[0].modelled_mm[i]);
        }
    }
    assert_eq!(compared, 2);
}

#[test]
#[ignore = "slow (about 31 s in release): the derivation with the gripper identified per combination, printed for docs/stiffness.md"]
fn garbled_exponents_with_the_gripper_identified() {
    use kinematics::stiffness::analysis::*;
    use kinematics::stiffness::arm::*;
    // Start from the first implementation's assumed gripper, so that the identified default
    // does not decide its own exponents.
    let mut start = ArmStiffness::default();
    ArmParam::GripperParallel.set(&mut start, 2.4e5);
    ArmParam::GripperPerpendicular.set(&mut start, 1.2e5);
    let three = [
        GarbledValue::D0Main,
        GarbledValue::Link5,
        GarbledValue::Drive4,
    ];
    let grip = [
        ArmParam::GripperTension,
        ArmParam::GripperParallel,
        ArmParam::GripperPerpendicular,
    ];
    let mut best = Vec::new();
    for reading in [FixationReading::DriveD0, FixationReading::DriveD0AndLink5] {
        let cases = load_cases_read_as(reading);
        let r = rank_exponents(&start, &three, &cases, &grip, 100).unwrap();
        println!("{reading:?}: exponents of {three:?}, R, cases 1-8 mm, gripper tension / parallel / perpendicular N/m");
        for f in r.iter().take(12) {
            println!(
                "{:?} R {:.4} [{}] gripper [{}]",
                f.exponents,
                f.residual,
                f.modelled_mm
                    .iter()
                    .map(|v| format!("{v:.3}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                grip.map(|p| format!("{:.3e}", p.get(&f.arm))).join(", ")
            );
        }
        for e in [2, 3] {
            let f = r.iter().find(|f| f.exponents == [e, 6, 4]).unwrap();
            println!(
                "D0 main 10^{e}: R {:.4}, gripper parallel {:.3e}",
                f.residual,
                ArmParam::GripperParallel.get(&f.arm)
            );
        }
        best.push(r[0].clone());
    }
    // Link 5 and drive 4 as derived; D0's main axis at 10^4 or above, and the reading of the
    // defaults better (as in `garbled_exponents_follow_from_the_load_cases`, no sourced
    // factor: the other reading's deviations stay within Table 5-2's 0.22 mm).
    assert_eq!(best[0].exponents[1..], [6, 4], "{:?}", best[0]);
    assert!(best[0].exponents[0] >= 4, "{:?}", best[0]);
    assert!(
        best[1].residual > best[0].residual,
        "{} vs {}",
        best[1].residual,
        best[0].residual
    );
}

#[test]
fn gripper_stiffness_is_identified_from_table_9_6() {
    use kinematics::stiffness::analysis::*;
    use kinematics::stiffness::arm::*;
    // The defaults of the gripper's lateral stiffnesses are this identification's result
    // (rounded): from the first implementation's assumed 2.4e5 and 1.2e5 N/m.
    let arm = ArmStiffness::default();
    let mut start = arm.clone();
    ArmParam::GripperParallel.set(&mut start, 2.4e5);
    ArmParam::GripperPerpendicular.set(&mut start, 1.2e5);
    let params = [ArmParam::GripperParallel, ArmParam::GripperPerpendicular];
    let fit = identify_arm_stiffness(&start, &params, &load_cases(), 200).unwrap();
    // The defaults print 3 digits (2.26e4, 2.23e4): the fit rounds to them, within half a
    // unit of the third digit (50 N/m).
    let half_unit = |v: f64| 0.5 * 10f64.powi(v.log10().floor() as i32 - 2);
    for p in params {
        let (got, want) = (p.get(&fit.arm), p.get(&arm));
        assert!(
            (got - want).abs() <= half_unit(want),
            "{p:?}: identified {got:e}, default {want:e}"
        );
    }
    // R at the defaults against R at the fit: the defaults lie in the rounding box around
    // the fit, and R, about quadratic and convex near its minimum, changes over that box by
    // at most its largest change at the box's corners.
    let corner_change = [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)]
        .iter()
        .map(|(a, b)| {
            let mut c = fit.arm.clone();
            for (p, sign) in params.iter().zip([a, b]) {
                let v = p.get(&fit.arm);
                p.set(&mut c, v + sign * half_unit(p.get(&arm)));
            }
            arm_residual(&c) - fit.residual
        })
        .fold(0.0, f64::max);
    let change = (fit.residual - arm_residual(&arm)).abs();
    eprintln!(
        "R start {:.4}, fit {:.7}, defaults {:.7}: change {change:.2e}, corners up to {corner_change:.2e}",
        arm_residual(&start),
        fit.residual,
        arm_residual(&arm)
    );
    assert!(change <= corner_change, "{change} vs {corner_change}");
}

#[test]
#[ignore = "slow (about 80 s in release): the two readings of drive D0's main axis, printed for docs/stiffness.md"]
fn d0_main_axis_readings_compared() {
    use kinematics::runner::Sequential;
    use kinematics::stiffness::analysis::*;
    use kinematics::stiffness::arm::*;
    use kinematics::stiffness::studies::*;
    // Drive D0's main axis prints 7.6735 with a garbled exponent; 10^3 (drive 1's class,
    // 7.0330e3) and 10^4 both fit Table 9-6. For each, the gripper's lateral stiffnesses are
    // identified as for the defaults (from the first implementation's 2.4e5 and 1.2e5 N/m,
    // everything else at its default), then the rounded values are run through the studies
    // as `paracal stiffness gravity-map --grid 23` and `influence --samples 100` run them.
    let params = [ArmParam::GripperParallel, ArmParam::GripperPerpendicular];
    let cases = load_cases();
    for d0 in [7.6735e4, 7.6735e3] {
        let mut start = ArmStiffness {
            d0_krz: d0,
            ..Default::default()
        };
        ArmParam::GripperParallel.set(&mut start, 2.4e5);
        ArmParam::GripperPerpendicular.set(&mut start, 1.2e5);
        for iters in [200, 400] {
            let fit = identify_arm_stiffness(&start, &params, &cases, iters).unwrap();
            println!(
                "D0 main {d0:e}, {iters} iterations: R {:.4}, parallel {:.4e}, perpendicular {:.4e}, cases [{}]",
                fit.residual,
                ArmParam::GripperParallel.get(&fit.arm),
                ArmParam::GripperPerpendicular.get(&fit.arm),
                mm_list(&fit.modelled_mm)
            );
        }
        // R against the parallel stiffness, the perpendicular one identified for each.
        for par in [2.26e4, 1e5, 1e6, 1e7, 1e8, 1e10] {
            let mut a = start.clone();
            ArmParam::GripperParallel.set(&mut a, par);
            let fit =
                identify_arm_stiffness(&a, &[ArmParam::GripperPerpendicular], &cases, 200).unwrap();
            println!(
                "  parallel {par:e}: R {:.4} (perpendicular {:.4e}), cases [{}]",
                fit.residual,
                ArmParam::GripperPerpendicular.get(&fit.arm),
                mm_list(&fit.modelled_mm)
            );
        }
    }
    // The readings as run (rounded values): the defaults; D0's main axis at 10^3 with the
    // gripper as identified for it (parallel to S it runs to the rigid limit, 2.23e10 N/m);
    // the same with 1e8 N/m parallel, to show that the results do not depend on how rigid.
    let readings = [
        (7.6735e4, 2.26e4, 2.23e4),
        (7.6735e3, 2.23e10, 2.23e4),
        (7.6735e3, 1e8, 2.23e4),
    ];
    let mut first_map: Option<Vec<Option<[f64; 3]>>> = None;
    for (d0, par, perp) in readings {
        let mut arm = ArmStiffness {
            d0_krz: d0,
            ..Default::default()
        };
        ArmParam::GripperParallel.set(&mut arm, par);
        ArmParam::GripperPerpendicular.set(&mut arm, perp);
        let modelled: Vec<f64> = cases
            .iter()
            .map(|c| model_load_case(&arm, c).unwrap())
            .collect();
        println!(
            "reading D0 main {d0:e}, gripper parallel {par:e}, perpendicular {perp:e}: R {:.4}, cases [{}]",
            arm_residual(&arm),
            modelled
                .iter()
                .map(|v| format!("{v:.3}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let map = gravity_map(
            &arm,
            &GravityMapRequest {
                grid: 23,
                ..Default::default()
            },
            &Sequential,
            &no_progress,
        )
        .unwrap();
        let (v, h) = (map.vertical_mm.unwrap(), map.horizontal_mm.unwrap());
        println!(
            "  gravity map grid 23: {} valid, {} invalid; vertical {:.4} / {:.4} / {:.4} mm, horizontal {:.4} / {:.4} / {:.4} mm",
            map.valid_poses, map.invalid_poses, v.min, v.mean, v.max, h.min, h.mean, h.max
        );
        let sags: Vec<Option<[f64; 3]>> = map.poses.iter().map(|p| p.sag_mm).collect();
        match &first_map {
            None => first_map = Some(sags),
            Some(f) => {
                let diff = f
                    .iter()
                    .zip(&sags)
                    .map(|(a, b)| {
                        let (a, b) = (Vector3::from(a.unwrap()), Vector3::from(b.unwrap()));
                        (a - b).norm()
                    })
                    .fold(0.0, f64::max);
                println!("  largest sag change from the first reading over the map: {diff:e} mm");
            }
        }
        let r = influence_report(
            &arm,
            &InfluenceRequest::default(),
            &Sequential,
            &no_progress,
        )
        .unwrap();
        for var in &r.variants {
            println!(
                "  influence {} ({} used, {} skipped): {}",
                var.variant,
                var.samples_used,
                var.samples_skipped,
                var.groups
                    .iter()
                    .map(|g| format!("{} {:.1} %", g.name, 100.0 * g.share))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            let share = |g: &str| var.groups.iter().find(|s| s.name == g).unwrap().share;
            let thesis: &[(&str, f64)] = if var.variant == "arm" {
                &[
                    ("actuators", 0.41),
                    ("base", 0.25),
                    ("links", 0.12),
                    ("joints", 0.09),
                ]
            } else {
                &[("base", 0.12), ("links", 0.29), ("joints", 0.21)]
            };
            let off: f64 = thesis.iter().map(|(g, t)| (share(g) - t).abs()).sum();
            println!(
                "    sum of the differences to the thesis' given shares: {:.1} percentage points",
                100.0 * off
            );
            if var.variant == "arm" {
                println!(
                    "    components: {}",
                    var.components
                        .iter()
                        .map(|c| format!(
                            "{} {:.1} % ({:.0} % of {})",
                            c.name,
                            100.0 * c.share,
                            100.0 * c.share_in_group,
                            c.group
                        ))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
        }
    }
}

#[test]
fn d0_main_axis_at_10_3_needs_a_gripper_rigid_parallel_to_s() {
    use kinematics::stiffness::analysis::*;
    use kinematics::stiffness::arm::*;
    // The other reading of drive D0's main axis (7.6735e3 N m/rad, drive 1's decade) against
    // the defaults (docs/stiffness.md, `d0_main_axis_readings_compared`). Cases 7 and 8 see
    // the main axis and the gripper's lateral stiffness parallel to S in series, so 10^3
    // fits them only with that gripper stiffness at 1e7 N/m or above.
    let default = ArmStiffness::default();
    let r_default = arm_residual(&default);
    let with = |par: f64| {
        let mut a = ArmStiffness {
            d0_krz: 7.6735e3,
            ..Default::default()
        };
        ArmParam::GripperParallel.set(&mut a, par);
        a
    };
    let r = |par: f64| arm_residual(&with(par));
    let cases = load_cases();
    let deviations = |a: &ArmStiffness| -> Vec<f64> {
        cases
            .iter()
            .map(|c| (model_load_case(a, c).unwrap() - c.measured_mm).abs())
            .collect()
    };
    // At 10^3 with the defaults' soft gripper, cases 7 and 8 deviate by more than Table 5-2's
    // largest model-measurement deviation (0.22 mm).
    let soft = deviations(&with(2.26e4));
    assert!(soft[6] > 0.22 && soft[7] > 0.22, "{soft:?}");
    // Only cases 7 and 8 load the gripper parallel to S, in series with the main axis; their
    // displacement falls as it stiffens, and stays above the measured 0.98 / 1.00 mm even
    // when rigid (1.016 mm), so R falls monotonically.
    let stiffer = [2.26e4, 1e5, 1e6, 1e7, 1e8];
    let rs: Vec<f64> = stiffer.iter().map(|&k| r(k)).collect();
    assert!(rs.windows(2).all(|w| w[1] < w[0]), "{stiffer:?}: {rs:?}");
    // From 1e8 N/m to rigid: 11.53 N / 1e8 N/m = 1.2e-4 mm less in cases 7 and 8, which R
    // weighs by about (d7 / R) (1 + 1 / 0.98) = 0.4 (eq. 5.54-5.56), so below 1e-4.
    assert!((r(1e8) - r(2.23e10)).abs() < 1e-4);
    // Rigid parallel to S, the 10^3 reading also meets Table 5-2's agreement (mean 0.13 mm,
    // max 0.22 mm), so the load cases cannot exclude it; its R lies above the defaults'.
    let rigid = deviations(&with(2.23e10));
    let mean = rigid.iter().sum::<f64>() / rigid.len() as f64;
    let max = rigid.iter().cloned().fold(0.0, f64::max);
    assert!(mean <= 0.13 && max <= 0.22, "{rigid:?}");
    assert!(r(2.23e10) > r_default, "{} vs {r_default}", r(2.23e10));
    // Case 2 tells them apart most: it leaves the 0.03 mm band of eq. 5.55 with 10^3.
    let case2 = &cases[1];
    let off = |a: &ArmStiffness| (model_load_case(a, case2).unwrap() - case2.measured_mm).abs();
    assert!(off(&default) < 0.03 && off(&with(2.23e10)) > 0.03);
    // The self-weight sag sees neither value: gravity is parallel to the main axis and the
    // gripper carries no weight.
    for q in [
        [10.0, 100.0, 10.0],
        [-45.0, 145.0, 40.0],
        [30.0, 62.0, -18.0],
    ] {
        let q = q.map(f64::to_radians);
        let a = gravity_sag(&default, &q).unwrap();
        let b = gravity_sag(&with(1e8), &q).unwrap();
        // Rounding only: the gripper's 1e8 N/m beside drives of 1e3-1e5 N m/rad conditions
        // the reduced matrix at about 1e5 to 1e7, so f64's 1e-16 gives up to about 1e-9
        // relative (measured 2.4e-13 to 1.6e-12 at these poses, 2026-12-24).
        assert!((a - b).norm() < 1e-9 * a.norm(), "{a} {b}");
    }
}

/// Displacements in mm to three decimals, comma separated.
fn mm_list(v: &[f64]) -> String {
    v.iter()
        .map(|v| format!("{v:.3}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Load tests of an arm whose drives 1 and 4 differ from the model: the identification
/// recovers them (simulate, perturb, identify), and R drops from the model's to nearly 0.
#[test]
fn a_stiffness_value_no_load_test_sees_is_refused() {
    use kinematics::stiffness::arm::ArmStiffness;
    use kinematics::stiffness::studies::*;
    // A force along x at the TCP of the stretched-up arm, measured along z: drive 1 does not
    // enter it, so it cannot be identified from it.
    let test = LoadTest {
        joints_deg: [0.0, 90.0, 0.0],
        without_link3: false,
        d0_fixed: false,
        at: "tcp".into(),
        force_n: [10.0, 0.0, 0.0],
        axis: "z".into(),
        measured_mm: 0.1,
    };
    let req = |values: &[&str]| StiffnessIdentifyRequest {
        values: values.iter().map(|v| v.to_string()).collect(),
        cases: Some(vec![test.clone()]),
        iterations: 50,
        cross_validate: false,
    };
    let e = identify_report(
        &ArmStiffness::default(),
        &req(&["drive1"]),
        &Sequential,
        &no_progress,
    )
    .unwrap_err();
    assert!(
        e.contains("'drive1' does not change any of the load tests"),
        "{e}"
    );
}

/// A value the fit takes 100 times away from its start is named (`RUNAWAY`): three tests
/// whose displacements the model overstates six to fourteen times, with only drive 4 free,
/// push it towards rigid (a new user's walk-through: 8.5e4 -> 1.4e13 N m/rad with R hardly
/// lower, and no word of it). The eight tests of Table 9-6 with the thesis' five values
/// keep every value within the bound and give no warning.
#[test]
fn a_stiffness_value_that_runs_away_is_named() {
    use kinematics::stiffness::arm::ArmStiffness;
    use kinematics::stiffness::studies::*;
    let test =
        |joints_deg: [f64; 3], d0_fixed, at: &str, force_n, axis: &str, measured_mm| LoadTest {
            joints_deg,
            without_link3: at == "joint_a",
            d0_fixed,
            at: at.into(),
            force_n,
            axis: axis.into(),
            measured_mm,
        };
    let tests = vec![
        test(
            [0.0, 90.0, 0.0],
            false,
            "tcp",
            [0.0, 0.0, -100.0],
            "z",
            -0.5,
        ),
        test(
            [10.0, 100.0, 10.0],
            true,
            "tcp",
            [100.0, 0.0, 0.0],
            "x",
            0.3,
        ),
        test(
            [-10.0, 120.0, 20.0],
            false,
            "joint_a",
            [0.0, 100.0, 0.0],
            "y",
            0.2,
        ),
    ];
    let req = StiffnessIdentifyRequest {
        values: vec!["drive4".into()],
        cases: Some(tests),
        iterations: 300,
        cross_validate: false,
    };
    let r = identify_report(&ArmStiffness::default(), &req, &Sequential, &no_progress).unwrap();
    let v = &r.values[0];
    assert!(v.identified / v.start > RUNAWAY, "{v:?}");
    assert!(
        r.warnings.len() == 1 && r.warnings[0].starts_with("drive4 went from"),
        "{:?}",
        r.warnings
    );
    let table = identify_report(
        &ArmStiffness::default(),
        &StiffnessIdentifyRequest::default(),
        &Sequential,
        &no_progress,
    )
    .unwrap();
    assert!(table.warnings.is_empty(), "{:?}", table.values);
}

#[test]
fn stiffness_identification_recovers_drives_from_load_tests() {
    use kinematics::stiffness::analysis::ArmParam;
    use kinematics::stiffness::arm::{model_load_case, ArmStiffness};
    use kinematics::stiffness::studies::*;
    let model = ArmStiffness::default();
    let mut truth = model.clone();
    ArmParam::Drive1.set(&mut truth, 1.3 * model.drive1_k);
    ArmParam::Drive4.set(&mut truth, 0.7 * model.drive4_k);
    // Table 9-5's tests plus two poses away from phi1 = 90 deg, "measured" on the truth.
    let mut tests: Vec<LoadTest> = [
        (
            [0.0, 90.0, 0.0],
            true,
            true,
            "joint_a",
            [-98.1, 0.0, 0.0],
            "x",
        ),
        (
            [0.0, 90.0, 0.0],
            true,
            true,
            "joint_b",
            [0.0, 0.0, 98.1],
            "z",
        ),
        ([0.0, 90.0, 0.0], false, true, "tcp", [0.0, 0.0, 46.66], "z"),
        ([0.0, 90.0, 0.0], false, true, "tcp", [46.66, 0.0, 0.0], "x"),
        (
            [10.0, 110.0, 20.0],
            false,
            false,
            "tcp",
            [0.0, 0.0, -40.0],
            "z",
        ),
        (
            [-20.0, 70.0, 10.0],
            false,
            false,
            "tcp",
            [30.0, 0.0, 0.0],
            "x",
        ),
    ]
    .into_iter()
    .map(|(q, no3, d0, at, f, axis)| LoadTest {
        joints_deg: q,
        without_link3: no3,
        d0_fixed: d0,
        at: at.into(),
        force_n: f,
        axis: axis.into(),
        measured_mm: 0.0,
    })
    .collect();
    let req = |tests: &[LoadTest]| StiffnessIdentifyRequest {
        values: vec!["drive1".into(), "drive4".into()],
        cases: Some(tests.to_vec()),
        iterations: 400,
        cross_validate: false,
    };
    let err = req(&tests).validate().unwrap_err();
    assert!(err.contains("cases[0].measured_mm"), "{err}");
    // Any non-zero value passes validation; the cases then give the truth's displacements.
    for t in tests.iter_mut() {
        t.measured_mm = 1.0;
    }
    let (_, truth_cases) = req(&tests).validate().unwrap();
    for (t, c) in tests.iter_mut().zip(&truth_cases) {
        t.measured_mm = model_load_case(&truth, c).unwrap();
    }
    let r = identify_report(&model, &req(&tests), &Sequential, &no_progress).unwrap();
    assert_eq!(r.source, "given");
    eprintln!(
        "R {} -> {}; identified {:?}",
        r.residual_before,
        r.residual_after,
        r.values
            .iter()
            .zip([truth.drive1_k, truth.drive4_k])
            .map(|(p, t)| p.identified / t - 1.0)
            .collect::<Vec<_>>()
    );
    // Eq. 5.55: a test within 0.03 mm of its measurement adds at most 0.05 x 0.03 mm to R, so
    // R above 0.03 means the 30 % offsets move some test out of that band...
    assert!(r.residual_before > 0.03, "R before {}", r.residual_before);
    // ... and every test back inside it leaves R at most sqrt(6) x 0.05 x 0.03 mm.
    let in_band = (tests.len() as f64).sqrt() * 0.05 * 0.03;
    assert!(r.residual_after <= in_band, "R after {}", r.residual_after);
    // The "measurements" are exact, so what remains is Nelder-Mead's convergence. 1 % is
    // what a load test could resolve: a value 1 % off changes a displacement of about 1 mm
    // by at most 0.01 mm, the dial indicator's resolution (section 5.4.1), and it is a
    // thirtieth of the 30 % offsets to be found. (Today the fit lands within 1e-5.)
    for (p, want) in r.values.iter().zip([truth.drive1_k, truth.drive4_k]) {
        assert!(
            (p.identified / want - 1.0).abs() < 0.01,
            "{}: {} vs truth {}",
            p.name,
            p.identified,
            want
        );
    }
    // Bad requests name what is wrong.
    let mut bad = req(&tests);
    bad.values = vec!["drive9".into()];
    assert!(identify_report(&model, &bad, &Sequential, &no_progress)
        .unwrap_err()
        .contains("values: unknown value 'drive9'"));
    let mut bad = req(&tests);
    bad.cases.as_mut().unwrap()[2].axis = "w".into();
    assert!(identify_report(&model, &bad, &Sequential, &no_progress)
        .unwrap_err()
        .contains("cases[2].axis"));
    let mut bad = req(&tests);
    bad.cases.as_mut().unwrap().truncate(1);
    assert!(identify_report(&model, &bad, &Sequential, &no_progress)
        .unwrap_err()
        .contains("cannot determine 2 values"));

    // Leave one out: each test predicted from the values identified on the other five. With
    // exact measurements a fold recovers the values as the fit on all six does (within 1 %,
    // above). Every test measures along its own force, and that compliance (f^T K^-1 f) falls
    // monotonically as any stiffness rises, so with every value within 1 % of the truth it
    // lies between the arms 1 % softer and 1 % stiffer throughout: within 1 / 0.99 - 1 =
    // 1.02 % of the truth's displacement. (The report does not give a fold's values; each
    // fold runs the same fit on five of the same exact tests, whose values the six-test fit
    // above recovers within 1 %.)
    let mut cv_req = req(&tests);
    cv_req.cross_validate = true;
    let r = identify_report(&model, &cv_req, &Sequential, &no_progress).unwrap();
    let cv = r.cross_validation.expect("asked for");
    assert_eq!(cv.predicted, tests.len(), "{cv:?}");
    for h in &cv.cases {
        let p = h.predicted_mm.unwrap();
        assert!(
            (p - h.measured_mm).abs() <= (1.0 / 0.99 - 1.0) * h.measured_mm.abs(),
            "test {}: predicted {p}, truth {}",
            h.case,
            h.measured_mm
        );
    }
    // The model left as it is (drive 4 alone identified) predicts worse than it fits: the
    // 30 % of drive 1 that it cannot take up shows in the tests drive 1 carries.
    cv_req.values = vec!["drive4".into()];
    let r = identify_report(&model, &cv_req, &Sequential, &no_progress).unwrap();
    let cv = r.cross_validation.unwrap();
    assert!(
        cv.residual.unwrap() > r.residual_after,
        "{cv:?} vs {}",
        r.residual_after
    );
    // Two tests for two values: leaving one out leaves one test, which cannot determine them.
    cv_req.values = vec!["drive1".into(), "drive4".into()];
    cv_req.cases.as_mut().unwrap().truncate(2);
    let cv = identify_report(&model, &cv_req, &Sequential, &no_progress)
        .unwrap()
        .cross_validation
        .unwrap();
    assert_eq!(cv.predicted, 0);
    assert_eq!(cv.residual, None);
    for h in &cv.cases {
        assert_eq!(
            h.not_predicted.as_deref(),
            Some("1 other test cannot determine 2 values")
        );
    }
    // Tests at one pose and one direction with D0 free: the D0 tilts and link 5 move each of
    // them in one proportion (98.1 N and 50 N), so they cannot tell the two apart, and the
    // identification says so instead of returning a split that the start decides. With D0
    // fixed a third test sees link 5 alone and separates them, but only while it is in.
    let at_a = |f: f64, d0_fixed: bool| LoadTest {
        joints_deg: [0.0, 90.0, 0.0],
        without_link3: true,
        d0_fixed,
        at: "joint_a".into(),
        force_n: [f, 0.0, 0.0],
        axis: "x".into(),
        measured_mm: f / 50.0,
    };
    cv_req.values = vec!["d0_tilt".into(), "link5".into()];
    cv_req.cases = Some(vec![at_a(-98.1, false), at_a(-50.0, false)]);
    let e = identify_report(&model, &cv_req, &Sequential, &no_progress).unwrap_err();
    assert!(e.contains("do not tell d0_tilt, link5 apart"), "{e}");
    cv_req.cases.as_mut().unwrap().push(at_a(-98.1, true));
    let cv = identify_report(&model, &cv_req, &Sequential, &no_progress)
        .unwrap()
        .cross_validation
        .unwrap();
    assert_eq!(cv.predicted, 2, "{cv:?}");
    assert_eq!(
        cv.cases[2].not_predicted.as_deref(),
        Some("the other tests do not tell d0_tilt, link5 apart"),
        "{cv:?}"
    );
}

/// Table 9-6 from values not fitted to the case compared (issue 19's acceptance: each
/// modelled case within 15 % or 0.05 mm of the thesis' modelled column). Of the values taken
/// from Table 9-6, the garbled exponents of link 5 and drive 4 are ranked on cases 1-4 and
/// the gripper's lateral stiffnesses identified on all eight (docs/stiffness.md). Each case
/// is left out of both in turn: the exponents ranked on the other cases of 1-4 and the
/// gripper identified on the other seven, from the first implementation's assumed 2.4e5 and
/// 1.2e5 N/m, through `identify_report`'s cross-validation. What this protects is
/// docs/stiffness.md's statement: the exponents do not depend on any single case; case 5
/// alone sees the gripper's stiffness perpendicular to S, so it cannot be predicted from the
/// others; cases 1, 2, 6, 7 and 8 are within the acceptance's tolerance and cases 3 and 4
/// are not (0.072 and 0.056 mm below the thesis' model, "What would close cases 3 and 4").
#[test]
fn table_9_6_each_case_from_values_not_fitted_to_it() {
    use kinematics::stiffness::analysis::*;
    use kinematics::stiffness::arm::*;
    use kinematics::stiffness::studies::*;
    let arm = ArmStiffness::default();
    let cases = load_cases();
    let two = [GarbledValue::Link5, GarbledValue::Drive4];
    // Leaving out one of cases 5-8 ranks on all of 1-4: `garbled_exponents_follow_from_the_load_cases`.
    for left in 1..=4u32 {
        let others: Vec<LoadCase> = cases
            .iter()
            .filter(|c| c.case != left && c.case <= 4)
            .copied()
            .collect();
        let r = rank_exponents(&arm, &two, &others, &[], 0).unwrap();
        assert_eq!(
            r[0].exponents,
            exponents_of(&arm, &two),
            "case {left} left out: {:?}",
            r[0]
        );
    }
    let mut start = arm.clone();
    ArmParam::GripperParallel.set(&mut start, 2.4e5);
    ArmParam::GripperPerpendicular.set(&mut start, 1.2e5);
    let req = StiffnessIdentifyRequest {
        values: vec!["gripper_parallel".into(), "gripper_perpendicular".into()],
        cases: None,
        iterations: 200,
        cross_validate: true,
    };
    let cv = identify_report(&start, &req, &Sequential, &no_progress)
        .unwrap()
        .cross_validation
        .unwrap();
    let mut within = Vec::new();
    for (h, c) in cv.cases.iter().zip(&cases) {
        let thesis = c.thesis_modelled_mm;
        match h.predicted_mm {
            None => println!(
                "case {}: not predicted ({})",
                h.case,
                h.not_predicted.as_deref().unwrap_or("")
            ),
            Some(p) => {
                let off = p - thesis;
                println!(
                    "case {}: predicted {p:.3} mm, thesis' model {thesis:.3}, measured {:.2}: {off:+.3} mm ({:+.1} %)",
                    h.case,
                    c.measured_mm,
                    100.0 * off / thesis.abs()
                );
                // Issue 19: within 15 % or 0.05 mm.
                if off.abs() <= 0.05 || off.abs() <= 0.15 * thesis.abs() {
                    within.push(h.case);
                }
            }
        }
    }
    assert_eq!(cv.cases[4].only_this_test_sees, ["gripper_perpendicular"]);
    assert!(cv.cases[4].predicted_mm.is_none());
    assert_eq!(within, [1, 2, 6, 7, 8], "{cv:?}");
    // Case 5 by the text instead: section 5.3.4 makes the stiffness perpendicular to S the
    // parallel one reduced by the rubber's rotational compliance, so at most the parallel
    // one. With the parallel one identified on the other seven cases, the perpendicular one
    // equal to it gives the least case 5 can be.
    let others: Vec<LoadCase> = cases.iter().filter(|c| c.case != 5).copied().collect();
    let fit = identify_arm_stiffness(&start, &[ArmParam::GripperParallel], &others, 200).unwrap();
    let mut bound = fit.arm;
    let parallel = ArmParam::GripperParallel.get(&bound);
    ArmParam::GripperPerpendicular.set(&mut bound, parallel);
    let least = model_load_case(&bound, &cases[4]).unwrap();
    let mut softer = bound.clone();
    ArmParam::GripperPerpendicular.set(&mut softer, 0.5 * parallel);
    assert!(model_load_case(&softer, &cases[4]).unwrap() > least);
    let thesis = cases[4].thesis_modelled_mm;
    println!(
        "case 5: at least {least:.3} mm (perpendicular = parallel), thesis' model {thesis:.3}"
    );
    assert!((least - thesis).abs() <= 0.05, "{least} vs {thesis}");
}

/// Table 9-7's verification positions read right. The nominal hybrid model's TCP at each
/// position's joints differs from the table's TCP by a shift along link k alone (the
/// direction of phi4 in the arm plane turned by phi0), the same length at all eight
/// positions: the table's point lies that far short of the kinematic TCP, as a measured
/// target would. A misread angle or frame would not leave a shift of one length along one
/// link. Every case gives a displacement with a positive component along its load (the
/// stiffness matrix is positive definite).
#[test]
fn table_9_7_positions_and_their_modelled_displacements() {
    use kinematics::stiffness::arm::ArmStiffness;
    use kinematics::stiffness::studies::verification_report;
    use kinematics::Model;
    let r = verification_report(&ArmStiffness::default()).expect("report");
    assert_eq!(r.cases.len(), 24);
    // The rounding budget of a position (mm): the table prints the TCP to 0.1 mm (its three
    // coordinates within 0.05 mm: a vector of up to sqrt(3) x 0.05 mm) and the joints to
    // 0.01 deg (ASSUMED for all three; within 0.005 deg, times the TCP's change per degree).
    let hybrid = kinematics::paragrip::HybridModel::default();
    let nominal = vec![0.0; hybrid.parameters().len()];
    let tcp_mm = |q: [f64; 3]| {
        hybrid.position(
            &nominal,
            &kinematics::model::Observation::from_joints(q.map(f64::to_radians).to_vec()),
        ) * 1e3
    };
    let budget = |q: [f64; 3]| {
        let per_deg: f64 = (0..3)
            .map(|j| {
                let (mut a, mut b) = (q, q);
                a[j] += 0.5;
                b[j] -= 0.5;
                (tcp_mm(a) - tcp_mm(b)).norm()
            })
            .sum();
        3f64.sqrt() * 0.05 + 0.005 * per_deg
    };
    let mut shifts = Vec::new();
    let mut budgets = Vec::new();
    for c in r.cases.iter().filter(|c| c.axis == "x") {
        let [q0, _, q4] = c.joints_deg.map(f64::to_radians);
        let u = [q4.cos() * q0.cos(), q4.cos() * q0.sin(), q4.sin()];
        let o: Vec<f64> = (0..3)
            .map(|i| c.model_tcp_mm[i] - 1e3 * c.position_m[i])
            .collect();
        let along: f64 = (0..3).map(|i| o[i] * u[i]).sum();
        let across = (0..3)
            .map(|i| (o[i] - along * u[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let b = budget(c.joints_deg);
        eprintln!(
            "position {}: shift along link k {along:.2} mm, across {across:.2} mm, rounding \
             budget {b:.2} mm",
            c.position
        );
        // Off the line along link k by the table's rounding at most.
        assert!(across <= b, "position {}: {o:?}", c.position);
        shifts.push(along);
        budgets.push(b);
    }
    // One length at every position: any two shifts differ by their two budgets at most.
    for i in 0..shifts.len() {
        for k in 0..i {
            assert!(
                (shifts[i] - shifts[k]).abs() <= budgets[i] + budgets[k],
                "shifts {shifts:?}, budgets {budgets:?}"
            );
        }
    }
    for c in &r.cases {
        assert!(
            c.along_load_mm > 0.0,
            "case {}: {:?}",
            c.case,
            c.modelled_mm
        );
    }
}

/// What would close cases 3 and 4 of Table 9-6 (docs/stiffness.md, "What would close cases
/// 3 and 4"): each value on the load path of case 3 (link 3 removed, 98.1 N vertical at
/// joint B: link 4, joint B0's bearings, drive 4, link 5, and D0 in case 4) is made softer
/// by the factor that brings case 3 to the thesis' modelled 0.183 mm, everything else at
/// its default; printed with every case's difference from the thesis' modelled column and
/// R against the measurements. A sensitivity, not a fit: the defaults do not change.
#[test]
#[ignore = "cargo test -p kinematics --release --test kinematics what_closes_cases_3_and_4 -- --ignored --nocapture"]
fn what_closes_cases_3_and_4() {
    use kinematics::stiffness::arm::*;
    use kinematics::stiffness::elements::Bearing;
    let soften_bearing = |b: &mut Bearing, f: f64| {
        // `scaled(c, s)` is s times stiffer; 1 / f is f times softer.
        b.radial = scaled(&b.radial, 1.0 / f);
        b.axial = scaled(&b.axial, 1.0 / f);
        if let Some(t) = &mut b.tilt {
            *t = scaled(t, 1.0 / f);
        }
        for c in [&mut b.radial_with_moment, &mut b.axial_with_moment]
            .into_iter()
            .flatten()
        {
            c.curve = scaled(&c.curve, 1.0 / f);
        }
    };
    type Soften = Box<dyn Fn(&mut ArmStiffness, f64)>;
    let values: Vec<(&str, Soften)> = vec![
        ("drive 4", Box::new(|a, f| a.drive4_k /= f)),
        (
            "link 5 (kx, kz)",
            Box::new(|a, f| {
                a.link5_kx /= f;
                a.link5_kz /= f;
            }),
        ),
        ("link 5 kz alone", Box::new(|a, f| a.link5_kz /= f)),
        ("link 5 kx alone", Box::new(|a, f| a.link5_kx /= f)),
        ("link 4 kz", Box::new(|a, f| a.link4_k[2] /= f)),
        (
            "bearings FAG 3807 (A0, A, B0)",
            Box::new(move |a, f| soften_bearing(&mut a.bearing_3807, f)),
        ),
        (
            "D0 tilts and main axis",
            Box::new(|a, f| {
                a.d0_krx /= f;
                a.d0_kry /= f;
                a.d0_krz /= f;
            }),
        ),
    ];
    let cases = load_cases();
    let defaults = ArmStiffness::default();
    let case = |a: &ArmStiffness, k: usize| model_load_case(a, &cases[k - 1]).unwrap();
    println!(
        "defaults: case 3 {:.3}, case 4 {:.3} mm (thesis {:.3}, {:.3}), R {:.3}",
        case(&defaults, 3),
        case(&defaults, 4),
        cases[2].thesis_modelled_mm,
        cases[3].thesis_modelled_mm,
        arm_residual(&defaults)
    );
    for (name, soften) in &values {
        let at = |f: f64| {
            let mut a = defaults.clone();
            soften(&mut a, f);
            a
        };
        // Case 3 grows with the softening; bisect log f over 1..1e4.
        let target = cases[2].thesis_modelled_mm;
        let (mut lo, mut hi) = (0.0f64, 4.0f64);
        if case(&at(10f64.powf(hi)), 3) < target {
            println!(
                "{name}: 1e4 times softer still leaves case 3 at {:.3} mm",
                case(&at(1e4), 3)
            );
            continue;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if case(&at(10f64.powf(mid)), 3) < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let f = 10f64.powf(0.5 * (lo + hi));
        let a = at(f);
        let diffs: Vec<String> = cases
            .iter()
            .map(|c| {
                format!(
                    "{:+.3}",
                    model_load_case(&a, c).unwrap() - c.thesis_modelled_mm
                )
            })
            .collect();
        println!(
            "{name}: {f:.2} times softer; cases 1-8 minus the thesis' modelled: {}; R {:.3}",
            diffs.join(", "),
            arm_residual(&a)
        );
    }
}
