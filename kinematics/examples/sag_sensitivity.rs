//! Issue 19: why is the modelled self-weight sag of the PARAGRIP arm a third of the thesis'
//! (section 5.5, Fig. 5-24: vertical 0.15 / 0.63 / 1.28 mm min / mean / max)? Each row changes
//! one assumption the thesis text leaves open or prints ambiguously, and gives the sag over
//! the workspace grid together with what it does to the load cases the stiffness values were
//! fitted on (R of eq. 5.56 over Table 9-6, and cases 3 and 4, which the thesis models as
//! 0.183 and 0.210 mm, and case 8, the lateral load a bearing pair's play shows in). docs/stiffness.md ("Why the sag is smaller than the thesis'") reads
//! this table.
//!
//!     cargo run --release -p kinematics --example sag_sensitivity [GRID]
//!
//! GRID is the `Workspace::grid_deg` size (default 1000, about 1,100 poses).

use kinematics::paragrip::Workspace;
use kinematics::stiffness::analysis::{identify_arm_stiffness, load_case_residual, ArmParam};
use kinematics::stiffness::arm::{
    load_cases, model_load_case, node, ArmConfig, ArmPose, ArmStiffness,
};
use kinematics::stiffness::elements::Curve;
use kinematics::stiffness::SolveOptions;

/// A change to one arm pose's loads (masses), applied after `ArmStiffness::pose`.
type PoseChange = fn(&mut ArmPose);

fn unchanged(_: &mut ArmPose) {}

fn scale_masses(p: &mut ArmPose, f: f64) {
    for m in &mut p.point_masses {
        m.mass_kg *= f;
    }
    for b in &mut p.beam_weights {
        b.mass_kg *= f;
    }
}

/// The end-effector's mass hung at the TCP node (so the gripper's rubber carries it), as the
/// thesis' "masses of the joints as point forces" may mean for the spherical wrist.
fn end_effector_at_tcp(p: &mut ArmPose) {
    let tcp = p.tcp;
    for m in &mut p.point_masses {
        if m.node == node::LINKK_END {
            m.node = node::TCP;
            m.point = tcp;
        }
    }
}

/// `c` with `backlash` (m) added to every displacement: the play taken up before the balls
/// carry load.
fn with_backlash(c: &Curve, backlash: f64) -> Curve {
    Curve {
        points: c.points.iter().map(|p| [p[0], p[1] + backlash]).collect(),
    }
}

/// Vertical sag min / mean / max and horizontal mean over the grid, mm.
fn sag(arm: &ArmStiffness, change: &dyn Fn(&mut ArmPose), grid: &[[f64; 3]]) -> [f64; 4] {
    let opts = SolveOptions::default();
    let (mut lo, mut sum, mut hi, mut hsum) = (f64::INFINITY, 0.0, 0.0f64, 0.0);
    for q in grid {
        let q = q.map(f64::to_radians);
        let mut pose = arm
            .pose(&q, ArmConfig::default())
            .expect("a workspace pose");
        change(&mut pose);
        let d = pose
            .tcp_displacement(&pose.gravity_loads(), &opts)
            .expect("the arm's structure solves")
            * 1e3;
        let v = d[2].abs();
        lo = lo.min(v);
        hi = hi.max(v);
        sum += v;
        hsum += d[0].hypot(d[1]);
    }
    let n = grid.len() as f64;
    [lo, sum / n, hi, hsum / n]
}

/// R of eq. 5.56 over Table 9-6 and the modelled cases 3, 4 and 8 (mm), with the gripper's two
/// lateral stiffnesses fitted again when `refit` (they were fitted on the same table).
fn load_fit(arm: &ArmStiffness, refit: bool) -> (ArmStiffness, f64, [f64; 3]) {
    let cases = load_cases();
    let arm = if refit {
        identify_arm_stiffness(
            arm,
            &[ArmParam::GripperParallel, ArmParam::GripperPerpendicular],
            &cases,
            200,
        )
        .expect("the gripper refit runs")
        .arm
    } else {
        arm.clone()
    };
    let modelled: Vec<f64> = cases
        .iter()
        .map(|c| model_load_case(&arm, c).expect("a load case solves"))
        .collect();
    let measured: Vec<f64> = cases.iter().map(|c| c.measured_mm).collect();
    let r = load_case_residual(&measured, &modelled);
    (arm, r, [modelled[2], modelled[3], modelled[7]])
}

fn main() {
    let size: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1000);
    let grid = Workspace::default().grid_deg(size);
    let base = ArmStiffness::default();
    let literal_kx = {
        let mut a = base.clone();
        // Table 9-4 prints link 4's kx as "15353 105 N/m": 1.5353e5 read literally; the
        // model reads 1.5353e8.
        a.link4_k[0] = 1.5353e5;
        a
    };
    let transverse = {
        let mut a = base.clone();
        // The same digits as link 4's transverse (z) stiffness, 1.5353e6.
        a.link4_k[2] = 1.5353e6;
        a
    };
    let backlash = {
        let mut a = base.clone();
        // The curves of Figure 5-13 "take into account the backlash of the bearing" (section
        // 5.3.2), ours have none: 10 um added to every radial displacement of the FAG 3807
        // (joints A0, A, B0), the curve under a moment too.
        let b = &mut a.bearing_3807;
        b.radial = with_backlash(&b.radial, 10e-6);
        if let Some(c) = &mut b.radial_with_moment {
            c.curve = with_backlash(&c.curve, 10e-6);
        }
        a
    };
    let heavy_end_effector = {
        let mut a = base.clone();
        a.mass_end_effector = 1.0;
        a
    };
    let rows: Vec<(&str, &ArmStiffness, PoseChange, bool)> = vec![
        ("the model as it is", &base, unchanged, false),
        ("all masses x1.5", &base, |p| scale_masses(p, 1.5), false),
        ("all masses x2", &base, |p| scale_masses(p, 2.0), false),
        ("all masses x3", &base, |p| scale_masses(p, 3.0), false),
        (
            "link 4 kx 1.5353e5 (printed value, literal)",
            &literal_kx,
            unchanged,
            false,
        ),
        (
            "link 4 kx 1.5353e5, all masses x1.5",
            &literal_kx,
            |p| scale_masses(p, 1.5),
            false,
        ),
        (
            "end-effector 0.4 kg at the TCP node",
            &base,
            end_effector_at_tcp,
            false,
        ),
        (
            "end-effector 1.0 kg at the TCP node",
            &heavy_end_effector,
            end_effector_at_tcp,
            false,
        ),
        (
            "FAG 3807 radial backlash 10 um, gripper refitted",
            &backlash,
            unchanged,
            true,
        ),
        (
            "link 4 kz 1.5353e6, gripper refitted",
            &transverse,
            unchanged,
            true,
        ),
    ];
    let moving_kg = {
        let p = base
            .pose(&[0.0, 90f64.to_radians(), 0.0], ArmConfig::default())
            .expect("a workspace pose");
        p.point_masses.iter().map(|m| m.mass_kg).sum::<f64>()
            + p.beam_weights.iter().map(|b| b.mass_kg).sum::<f64>()
    };
    println!("the model's moving masses: {moving_kg:.2} kg");
    println!(
        "{} poses; thesis (section 5.5): vertical 0.15 / 0.63 / 1.28 mm, horizontal mean 0.25 mm; \
         cases 3, 4 and 8 modelled 0.183 / 0.210 / 0.981 mm (measured 0.16 / 0.18 / 1.00)",
        grid.len()
    );
    println!("| assumption | vertical min / mean / max (mm) | horizontal mean (mm) | R (Table 9-6) | case 3 | case 4 | case 8 |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for (name, arm, change, refit) in rows {
        let (arm, r, [c3, c4, c8]) = load_fit(arm, refit);
        let s = sag(&arm, &change, &grid);
        println!(
            "| {name} | {:.3} / {:.3} / {:.3} | {:.3} | {r:.3} | {c3:.3} | {c4:.3} | {c8:.3} |",
            s[0], s[1], s[2], s[3]
        );
    }
}
