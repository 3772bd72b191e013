//! Serial robots: the MDH chain against published forward kinematics, its analytic Jacobian
//! against finite differences, identification on simulated MDH data, the redundancy
//! analysis, and the importers of the public campaigns (those read `../shared/data` and skip
//! with a note when it is absent).

use std::path::PathBuf;

use kinematics::campaign::{parse_campaign, write_campaign};
use kinematics::dataset::arm_data;
use kinematics::identify::{identify, rank_analysis, IdentifyOptions};
use kinematics::import::{jacobi, landgraf, rigid_fit, DifSign};
use kinematics::mdh::{builtin, ur10_description, ur5_description, wam_description, MdhModel};
use kinematics::model::fd_column;
use kinematics::simulate::{random_truth, simulate, SimulationSpec};
use kinematics::{Model, Observation, ParameterSet};
use nalgebra::{Matrix3, Matrix4, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn obs_deg(q: &[f64]) -> Observation {
    Observation::from_joints(q.iter().map(|d| d.to_radians()).collect())
}

fn flange(desc: kinematics::mdh::RobotDescription) -> MdhModel {
    let mut d = desc;
    d.tool_mm = [0.0; 3];
    MdhModel::new(d).expect("valid description")
}

/// Standard (distal) DH, written independently of the MDH code: T = prod Rz Tz Tx Rx; the
/// flange's origin ([`standard_dh_axes`]).
fn standard_dh(rows: &[[f64; 4]], q_deg: &[f64]) -> Vector3<f64> {
    standard_dh_axes(rows, q_deg).1
}

/// Universal Robots' standard DH tables (d, a, alpha, theta) in mm and deg, from the UR
/// support article "DH parameters for calculations of kinematics and dynamics".
const UR5_DH: [[f64; 4]; 6] = [
    [89.159, 0.0, 90.0, 0.0],
    [0.0, -425.0, 0.0, 0.0],
    [0.0, -392.25, 0.0, 0.0],
    [109.15, 0.0, 90.0, 0.0],
    [94.65, 0.0, -90.0, 0.0],
    [82.3, 0.0, 0.0, 0.0],
];
const UR10_DH: [[f64; 4]; 6] = [
    [127.3, 0.0, 90.0, 0.0],
    [0.0, -612.0, 0.0, 0.0],
    [0.0, -572.3, 0.0, 0.0],
    [163.941, 0.0, 90.0, 0.0],
    [115.7, 0.0, -90.0, 0.0],
    [92.2, 0.0, 0.0, 0.0],
];
/// Barrett Technology, "WAM Arm Kinematics" (standard DH, no hand).
const WAM_DH: [[f64; 4]; 7] = [
    [0.0, 0.0, -90.0, 0.0],
    [0.0, 0.0, 90.0, 0.0],
    [550.0, 45.0, -90.0, 0.0],
    [0.0, -45.0, 90.0, 0.0],
    [300.0, 0.0, -90.0, 0.0],
    [0.0, 0.0, 90.0, 0.0],
    [60.0, 0.0, 0.0, 0.0],
];

#[test]
fn ur5_zero_and_upright_poses_match_the_published_kinematics() {
    let m = flange(ur5_description());
    let p = vec![0.0; m.parameters().len()];
    // UR's DH article: with all joints at 0 the flange is at x = a2 + a3, y = -(d4 + d6),
    // z = d1 - d5.
    let zero = m.position(&p, &obs_deg(&[0.0; 6])) * 1e3;
    assert!(
        (zero - Vector3::new(-817.25, -191.45, -5.491)).norm() < 1e-9,
        "{zero}"
    );
    // Arm upright (shoulder and wrist 1 at -90 deg, the UR "home" of the ROS driver): the
    // flange is d1 + |a2| + |a3| + d5 above the base, offset by d4 and d6.
    let up = m.position(&p, &obs_deg(&[0.0, -90.0, 0.0, -90.0, 0.0, 0.0])) * 1e3;
    assert!(
        (up - Vector3::new(0.0, -191.45, 1001.059)).norm() < 1e-9,
        "{up}"
    );
}

#[test]
fn mdh_tables_reproduce_standard_dh_forward_kinematics() {
    let mut rng = StdRng::seed_from_u64(3);
    let cases: [(MdhModel, &[[f64; 4]]); 3] = [
        (flange(ur5_description()), &UR5_DH),
        (flange(ur10_description()), &UR10_DH),
        (flange(wam_description()), &WAM_DH),
    ];
    for (m, dh) in cases {
        let p = vec![0.0; m.parameters().len()];
        for _ in 0..50 {
            let q: Vec<f64> = (0..dh.len())
                .map(|_| rng.random_range(-180.0..180.0))
                .collect();
            let ours = m.position(&p, &obs_deg(&q)) * 1e3;
            let theirs = standard_dh(dh, &q);
            assert!(
                (ours - theirs).norm() < 1e-9,
                "{}: {ours} vs {theirs} at {q:?}",
                m.name()
            );
        }
    }
}

#[test]
fn analytic_jacobian_matches_finite_differences() {
    let mut rng = StdRng::seed_from_u64(5);
    for name in ["ur5", "ur10", "wam"] {
        let m = builtin(name).expect("built-in");
        let truth = random_truth(m.parameters(), 11);
        let mut p = truth.si();
        // Also the parameters fixed by default, so every column is checked away from zero.
        for v in p.iter_mut() {
            *v += rng.random_range(-1e-3..1e-3);
        }
        let all: Vec<usize> = (0..p.len()).collect();
        for _ in 0..10 {
            let q: Vec<f64> = (0..m.joint_count())
                .map(|_| rng.random_range(-170.0..170.0))
                .collect();
            let o = obs_deg(&q);
            let (r, j) = m.position_jacobian(&p, &o, &all);
            assert!((r - m.position(&p, &o)).norm() < 1e-15);
            for &c in &all {
                let fd = fd_column(&m, &p, &o, c, 1e-6);
                let err = (j.column(c) - fd).norm();
                assert!(
                    err < 1e-7,
                    "{name} {}: {} vs {fd}",
                    m.parameters()[c].name,
                    j.column(c)
                );
            }
            let jq = m.joint_jacobian(&p, &o);
            for k in 0..q.len() {
                let mut a = o.clone();
                let mut b = o.clone();
                a.joints[k] += 1e-6;
                b.joints[k] -= 1e-6;
                let fd = (m.position(&p, &a) - m.position(&p, &b)) / 2e-6;
                assert!((jq.column(k) - fd).norm() < 1e-7, "{name} joint {k}");
            }
        }
    }
}

fn random_poses(n: usize, joints: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            (0..joints)
                .map(|_| rng.random_range(-160.0..160.0))
                .collect()
        })
        .collect()
}

#[test]
fn default_free_sets_are_identifiable_and_freeing_all_is_reported() {
    for (name, expected) in [("ur5", 25), ("ur10", 25), ("wam", 29)] {
        let m = builtin(name).expect("built-in");
        let set = ParameterSet::nominal(m.parameters());
        let free = set.free_indices();
        // 4 R + 1 identifiable parameters: position-only measurements of a TCP on the last
        // axis.
        assert_eq!(free.len(), expected, "{name}");
        let samples: Vec<_> = random_poses(100, m.joint_count(), 2)
            .iter()
            .map(|q| obs_deg(q))
            .collect();
        let p = set.si();
        let names: Vec<String> = set.names().iter().map(|s| s.to_string()).collect();
        let x = |cols: &[usize]| {
            let mut x = nalgebra::DMatrix::zeros(3 * samples.len(), cols.len());
            for (i, o) in samples.iter().enumerate() {
                let (_, j) = m.position_jacobian(&p, o, cols);
                x.view_mut((3 * i, 0), (3, cols.len())).copy_from(&j);
            }
            x
        };
        let (kept, redundant) = rank_analysis(&x(&free), &free, &names, 1e-6);
        assert!(redundant.is_empty(), "{name}: {redundant:?}");
        assert_eq!(kept.len(), expected);
        // Everything free: the rank analysis fixes exactly the surplus, with reasons.
        let all: Vec<usize> = (0..names.len()).collect();
        let (kept, redundant) = rank_analysis(&x(&all), &all, &names, 1e-6);
        assert_eq!(kept.len(), expected, "{name}: {redundant:#?}");
        assert_eq!(redundant.len(), names.len() - expected);
        assert!(redundant.iter().all(|r| !r.reason.is_empty()));
        // The base frame is kept whole (it comes first), joint 1 is not.
        assert!(kept.iter().take(6).copied().eq(0..6), "{name}");
        assert!(redundant.iter().any(|r| r.parameter == "j1.theta"));
    }
}

#[test]
fn identification_recovers_a_simulated_mdh_truth() {
    for name in ["ur5", "wam"] {
        let m = builtin(name).expect("built-in");
        let truth = random_truth(m.parameters(), 7);
        let nj = m.joint_count();
        // The PARAGRIP defaults for the rest (and whatever fields later issues add), with one
        // encoder noise entry per joint of this robot.
        let spec = SimulationSpec {
            identification_poses_deg: random_poses(80, nj, 9),
            reference_poses_deg: vec![],
            cmm_noise_mm: [0.0; 3],
            encoder_noise_deg: vec![0.0; nj],
            repeatability_deg: 0.0,
            ..SimulationSpec::paragrip(vec![], 4)
        };
        let c = simulate(&m, &truth.si(), &spec).expect("simulate");
        // Through the CSV, as a lab's file would come.
        let c = parse_campaign(&write_campaign(&c)).expect("parse");
        let data = arm_data(&c, None, &m).expect("arm data");
        let start = ParameterSet::nominal(m.parameters());
        let id = identify(
            &m,
            &start,
            &data.identification,
            &IdentifyOptions::default(),
        )
        .expect("identify");
        assert!(id.redundant.is_empty(), "{:?}", id.redundant);
        for (i, s) in m.parameters().iter().enumerate() {
            let err = (id.params.values[i] - truth.values[i]).abs();
            assert!(
                err < 1e-6,
                "{name} {}: {} vs truth {}",
                s.name,
                id.params.values[i],
                truth.values[i]
            );
        }
        assert!(id.r2_mm < 1e-6);

        // With noise (tracker 0.015 mm, encoders 0.001 deg) the truth is within 4 sigma.
        let mut noisy = spec.clone();
        noisy.identification_poses_deg = random_poses(300, nj, 10);
        noisy.cmm_noise_mm = [0.015; 3];
        noisy.encoder_noise_deg = vec![0.001; nj];
        let c = simulate(&m, &truth.si(), &noisy).expect("simulate");
        let data = arm_data(&c, None, &m).expect("arm data");
        let opts = IdentifyOptions {
            encoder_noise_rad: Some(vec![0.001f64.to_radians(); nj]),
            ..Default::default()
        };
        let id = identify(&m, &start, &data.identification, &opts).expect("identify");
        for (i, s) in m.parameters().iter().enumerate() {
            if let Some(sd) = id.std[i] {
                let z = (id.params.values[i] - truth.values[i]) / sd;
                assert!(z.abs() < 4.5, "{name} {}: z = {z}", s.name);
            }
        }
    }
}

#[test]
fn robot_description_from_json() {
    let text = r#"{
        "name": "planar3",
        "source": "test",
        "joints": [
            {"d_mm": 100},
            {"a_mm": 300},
            {"a_mm": 250}
        ],
        "tool_mm": [50, 0, 0],
        "encoder_noise_deg": [0.001, 0.001, 0.002],
        "fixed": ["j3.beta"]
    }"#;
    let m = MdhModel::from_json(text).expect("parses");
    assert_eq!(m.name(), "planar3");
    assert_eq!(m.joint_names(), ["q1", "q2", "q3"]);
    let p = vec![0.0; m.parameters().len()];
    let r = m.position(&p, &obs_deg(&[0.0, 90.0, 0.0])) * 1e3;
    // q2 = 90 deg turns links 2.. (a3 = 250, tool 50) about axis 2, at x = 300.
    assert!((r - Vector3::new(300.0, 300.0, 100.0)).norm() < 1e-9, "{r}");
    let set = ParameterSet::nominal(m.parameters());
    // Axes 2 and 3 are parallel to 1: beta free on j2, fixed on j3 as the file asks.
    assert!(set.free[set.index_of("j2.beta").expect("j2.beta")]);
    assert!(!set.free[set.index_of("j3.beta").expect("j3.beta")]);
    assert!(!set.free[set.index_of("j2.d").expect("j2.d")]);
    assert_eq!(m.encoder_noise().len(), 3);

    for (bad, what) in [
        ("{", "line"),
        (r#"{"name": "x", "joints": []}"#, "joints"),
        (
            r#"{"name": "x", "joints": [{"a_mm": 1}], "colour": 1}"#,
            "colour",
        ),
        (
            r#"{"name": "x", "joints": [{"a_mm": 1}], "fixed": ["j9.a"]}"#,
            "j9.a",
        ),
        (
            r#"{"name": "x", "joints": [{"a_mm": 1}], "encoder_noise_deg": [1, 2]}"#,
            "encoder noise",
        ),
    ] {
        let e = MdhModel::from_json(bad).expect_err(bad);
        assert!(e.0.contains(what), "{bad}: {e}");
    }
}

#[test]
fn rigid_fit_recovers_a_transform() {
    let rot = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 2.5).into_inner();
    let t = Vector3::new(1200.0, -3000.0, 40.0);
    let from: Vec<Vector3<f64>> = random_poses(20, 3, 1)
        .iter()
        .map(|v| Vector3::new(v[0], v[1], v[2]) * 5.0)
        .collect();
    let to: Vec<Vector3<f64>> = from.iter().map(|p| rot * p + t).collect();
    let reg = rigid_fit(&from, &to).expect("fit");
    assert!((reg.rotation - rot).norm() < 1e-9);
    assert!((reg.translation_mm - t).norm() < 1e-6);
    assert!((reg.rotation.determinant() - 1.0).abs() < 1e-12);
    assert!(rigid_fit(&from[..2], &to[..2]).is_none());
    let line: Vec<Vector3<f64>> = (0..5).map(|k| Vector3::x() * k as f64).collect();
    assert!(rigid_fit(&line, &line).is_none());
}

const JACOBI_HEADER: &str =
    "step_order,x_t,y_t,z_t,x_dif,y_dif,z_dif,joint_1,joint_2,joint_3,joint_4,joint_5,joint_6";

/// A Jacobi-style file for the nominal UR5: targets are its forward kinematics.
fn jacobi_file(bad_line: Option<(usize, &str)>) -> String {
    let m = builtin("ur5").expect("ur5");
    let p = vec![0.0; m.parameters().len()];
    let mut s = format!("{JACOBI_HEADER}\n");
    for (k, q) in random_poses(5, 6, 8).iter().enumerate() {
        let r = m.position(&p, &obs_deg(q)) * 1e3;
        let line = format!(
            "{k},{},{},{},1.0,-2.0,0.5,{}",
            r.x,
            r.y,
            r.z,
            q.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(",")
        );
        match bad_line {
            Some((l, text)) if l == k + 2 => s.push_str(text),
            _ => s.push_str(&line),
        }
        s.push('\n');
    }
    s
}

#[test]
fn jacobi_import_converts_and_rejects_malformed_rows() {
    let m = builtin("ur5").expect("ur5");
    let imp = jacobi(&jacobi_file(None), &m, DifSign::TargetMinusMeasured).expect("import");
    assert_eq!(imp.campaign.rows.len(), 5);
    // measured = target - dif, so the uncalibrated error is |dif| exactly.
    assert!((imp.uncalibrated_mean_mm - 5.25f64.sqrt()).abs() < 1e-9);
    let c = parse_campaign(&write_campaign(&imp.campaign)).expect("written file reads back");
    let data = arm_data(&c, None, &m).expect("fits the ur5");
    assert_eq!(data.identification.len(), 5);
    // The WAM has seven joints: the file does not fit it.
    let wam = builtin("wam").expect("wam");
    let e = jacobi(&jacobi_file(None), &wam, DifSign::TargetMinusMeasured).expect_err("6 joints");
    assert!(e[0].column.as_deref() == Some("joint_7"), "{e:?}");

    // A malformed number: its line and column.
    let text = jacobi_file(Some((4, "2,1,2,3,1,1,1,0,0,abc,0,0,0")));
    let e = jacobi(&text, &m, DifSign::TargetMinusMeasured).expect_err("bad row");
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(e[0].line, 4);
    assert_eq!(e[0].column.as_deref(), Some("joint_3"));
    assert!(
        e[0].to_string().starts_with("line 4, column joint_3"),
        "{}",
        e[0]
    );
    // A short row, an out of range joint, a repeated step.
    let text = jacobi_file(Some((3, "1,1,2,3")));
    let e = jacobi(&text, &m, DifSign::TargetMinusMeasured).expect_err("short row");
    assert_eq!((e.len(), e[0].line), (1, 3), "{e:?}");
    let text = jacobi_file(Some((5, "3,1,2,3,0,0,0,0,0,0,400,0,0")));
    let e = jacobi(&text, &m, DifSign::TargetMinusMeasured).expect_err("angle");
    assert_eq!((e[0].line, e[0].column.as_deref()), (5, Some("joint_4")));
    let text = jacobi_file(Some((5, "0,1,2,3,0,0,0,0,0,0,0,0,0")));
    let e = jacobi(&text, &m, DifSign::TargetMinusMeasured).expect_err("repeat");
    assert_eq!((e[0].line, e[0].column.as_deref()), (5, Some("step_order")));
    assert!(jacobi("", &m, DifSign::TargetMinusMeasured).is_err());
    assert!(jacobi(JACOBI_HEADER, &m, DifSign::TargetMinusMeasured).is_err());
}

const LANDGRAF_HEADER: &str = "Timestamp;Goal x;Goal y;Goal z;Goal roll;Goal pitch;Goal yaw;\
shoulder_pan_joint;shoulder_lift_joint;elbow_joint;wrist_1_joint;wrist_2_joint;wrist_3_joint;\
measurement_temperature;measurement_x;measurement_y;measurement_z;measurement_rx;\
measurement_ry;measurement_rz";

/// A Landgraf-style file: nominal UR10 positions moved into a tracker frame, decimal commas.
fn landgraf_file(bad: Option<(usize, &str)>) -> (String, Matrix3<f64>, Vector3<f64>) {
    let m = builtin("ur10").expect("ur10");
    let p = vec![0.0; m.parameters().len()];
    let rot = nalgebra::Rotation3::from_euler_angles(0.01, -0.02, 2.0).into_inner();
    let t = Vector3::new(2500.0, -1500.0, -1300.0);
    let mut s = format!("{LANDGRAF_HEADER}\n");
    for (k, q) in random_poses(6, 6, 12).iter().enumerate() {
        let r = m.position(&p, &obs_deg(q)) * 1e3;
        // tracker = R^T (base - t)
        let tr = rot.transpose() * (r - t);
        let qs: Vec<String> = q.iter().map(|d| d.to_radians().to_string()).collect();
        let line = format!(
            "2020071416{:02}{:02};0,8;0,6;0,9;1,5;1,5;1,5;{};23,5;{};{};{};-90,4;-59,8;-90,8",
            10 + k,
            k * 7,
            qs.join(";"),
            tr.x,
            tr.y,
            tr.z
        )
        .replace('.', ",");
        match bad {
            Some((l, text)) if l == k + 2 => s.push_str(text),
            _ => s.push_str(&line),
        }
        s.push_str("\r\n");
    }
    (s, rot, t)
}

#[test]
fn landgraf_import_registers_and_rejects_malformed_rows() {
    let m = builtin("ur10").expect("ur10");
    let (text, rot, t) = landgraf_file(None);
    let imp = landgraf(&text, &m).expect("import");
    assert_eq!(imp.campaign.rows.len(), 6);
    let reg = imp.registration.clone().expect("registration");
    assert!((reg.rotation - rot).norm() < 1e-9);
    assert!((reg.translation_mm - t).norm() < 1e-6);
    assert!(imp.uncalibrated_mean_mm < 1e-6);
    let r0 = &imp.campaign.rows[0];
    assert_eq!(r0.t_s, Some(0.0));
    // 16:11:07 minus 16:10:00.
    assert_eq!(imp.campaign.rows[1].t_s, Some(67.0));
    assert_eq!(r0.temp_c, Some(23.5));
    let c = parse_campaign(&write_campaign(&imp.campaign)).expect("reads back");
    assert!(c.extra_columns.contains(&"tracker_x_mm".to_string()));
    arm_data(&c, None, &m).expect("fits the ur10");

    // Spreadsheet-rounded timestamps: no t_s, and a note.
    let rounded = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                l.to_string()
            } else {
                format!("2,02011E+13{}", &l[14..])
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let imp = landgraf(&rounded, &m).expect("import");
    assert!(imp.campaign.rows.iter().all(|r| r.t_s.is_none()));
    assert!(imp.notes.iter().any(|n| n.contains("no t_s")));

    let bad = "20200714161000;0,8;0,6;0,9;1,5;1,5;1,5;0;0;0;0;0;0;23,5;1;2;x,y;0;0;0";
    let (text, _, _) = landgraf_file(Some((3, bad)));
    let e = landgraf(&text, &m).expect_err("bad row");
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(
        (e[0].line, e[0].column.as_deref()),
        (3, Some("measurement_z"))
    );
    let (text, _, _) = landgraf_file(Some((6, "20200714161000;1;2")));
    let e = landgraf(&text, &m).expect_err("short row");
    assert_eq!((e[0].line, e[0].column.as_deref()), (6, None));
    let e = landgraf(&text.replace(";elbow_joint;", ";elbow;"), &m).expect_err("header");
    assert_eq!(
        (e[0].line, e[0].column.as_deref()),
        (1, Some("elbow_joint"))
    );
    assert!(landgraf("a,b,c\n1,2,3\n", &m).is_err());
}

fn data_dir(sub: &str) -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    let path = dir.join(sub);
    if path.exists() {
        Some(path)
    } else {
        println!(
            "note: {} is absent; skipping the test on the public campaign",
            path.display()
        );
        None
    }
}

#[test]
fn ur5_grid_import_gives_the_published_uncalibrated_error() {
    let Some(path) = data_dir("ur5-jacobi/grid.csv") else {
        return;
    };
    let text = std::fs::read_to_string(&path).expect("read grid.csv");
    let m = builtin("ur5").expect("ur5");
    let imp = jacobi(&text, &m, DifSign::TargetMinusMeasured).expect("import");
    assert_eq!(imp.campaign.rows.len(), 1000);
    // Published: mean |dif| 2.635 mm. The targets sit 0.01 mm from the nominal model, so
    // measured vs nominal gives the same to that.
    assert!(
        (imp.uncalibrated_mean_mm - 2.635).abs() < 0.01,
        "{}",
        imp.uncalibrated_mean_mm
    );
    let c = parse_campaign(&write_campaign(&imp.campaign)).expect("reads back");
    let data = arm_data(&c, None, &m).expect("arm data");
    let start = ParameterSet::nominal(m.parameters());
    let id = identify(
        &m,
        &start,
        &data.identification,
        &IdentifyOptions::default(),
    )
    .expect("identify");
    let after = kinematics::accuracy::error_stats(&m, &id.params.si(), &data.identification);
    assert!(after.mean_mm < 0.2, "{after:?}");
}

#[test]
fn wam_grid_and_landgraf_series_import() {
    if let Some(path) = data_dir("wam-jacobi/grid.csv") {
        let text = std::fs::read_to_string(&path).expect("read");
        let m = builtin("wam").expect("wam");
        let imp = jacobi(&text, &m, DifSign::TargetMinusMeasured).expect("import");
        assert_eq!(imp.campaign.rows.len(), 216);
        assert!(
            (imp.uncalibrated_mean_mm - 17.11).abs() < 0.01,
            "{}",
            imp.uncalibrated_mean_mm
        );
    }
    if let Some(path) = data_dir("ur10-landgraf/Series_C/measurements_random_poses.csv") {
        let text = std::fs::read_to_string(&path).expect("read");
        let m = builtin("ur10").expect("ur10");
        let imp = landgraf(&text, &m).expect("import");
        assert_eq!(imp.campaign.rows.len(), 2773);
        assert!(
            imp.uncalibrated_mean_mm < 2.0,
            "{}",
            imp.uncalibrated_mean_mm
        );
        assert!(imp.campaign.rows.iter().all(|r| r.temp_c.is_some()));
    }
}

/// A robot described in a file (not built in) goes through the diagnosis and its calibration
/// file, which carries the description, so `evaluate` rebuilds geometry plus effects without
/// the original file; a transmission error in the truth is found on that robot.
#[test]
fn a_robot_of_ones_own_is_diagnosed_and_its_calibration_rebuilds_it() {
    use kinematics::diagnose::DiagnoseOptions;
    use kinematics::effects::{Augmented, Effect};
    use kinematics::report::{custom_robot, CalibrationFile};
    use kinematics::runner::Sequential;
    use kinematics::workflow::{diagnose_campaign, model_from_calibration};

    let mut desc = ur5_description();
    desc.name = "lab-arm".into();
    desc.joints[2].a_mm = -430.0; // not the UR5 any more
    let m = MdhModel::new(desc.clone()).expect("model");
    assert!(kinematics::model_by_name("lab-arm").is_none());
    assert_eq!(custom_robot(&m).as_ref(), Some(&desc));
    assert!(custom_robot(&builtin("ur5").unwrap()).is_none());

    // Truth: random geometry plus a once-per-revolution error of joint 2 (0.02 deg).
    let effect = Effect::Transmission {
        joint: 1,
        orders: vec![1],
    };
    let truth_model = Augmented::new_on(&m, vec![effect.clone()]).expect("augmented");
    let mut truth = ParameterSet::nominal(truth_model.parameters());
    let geometry = random_truth(m.parameters(), 21);
    for (i, v) in geometry.values.iter().enumerate() {
        truth.values[i] = *v;
    }
    truth.set("transmission_q2.a1", 0.02).unwrap();
    truth.set("transmission_q2.b1", -0.015).unwrap();
    let spec = SimulationSpec {
        identification_poses_deg: random_poses(120, 6, 31),
        reference_poses_deg: vec![],
        cmm_noise_mm: [0.005; 3],
        encoder_noise_deg: vec![0.0; 6],
        repeatability_deg: 0.0,
        ..SimulationSpec::paragrip(vec![], 5)
    };
    let c = simulate(&truth_model, &truth.si(), &spec).expect("simulate");
    let c = parse_campaign(&write_campaign(&c)).expect("parse");
    let start = ParameterSet::nominal(m.parameters());
    let opts = DiagnoseOptions {
        cmm_noise_mm: Some(0.005),
        only: Some(vec![
            "transmission_q2".into(),
            "scale_q3".into(),
            "drift".into(),
        ]),
        ..Default::default()
    };
    let report = diagnose_campaign(&m, &start, &c, None, &opts, &Sequential).expect("diagnose");
    assert_eq!(report.model, "lab-arm");
    assert_eq!(report.effects, vec!["transmission_q2".to_string()]);
    assert!(
        report.after.identification.rms_mm < 0.5 * report.before.identification.rms_mm,
        "{} -> {}",
        report.before.identification.rms_mm,
        report.after.identification.rms_mm
    );

    // The calibration file as `diagnose --out` writes it, through JSON, rebuilt.
    let calib = report.calibration_file(&m);
    let text = serde_json::to_string(&calib).unwrap();
    let back: CalibrationFile = serde_json::from_str(&text).unwrap();
    let rebuilt = model_from_calibration(&back).expect("rebuilt");
    assert_eq!(rebuilt.name(), "lab-arm");
    let p = kinematics::report::parameters_from_file(rebuilt.parameters(), &back.parameters)
        .expect("parameters");
    let data = arm_data(&c, None, rebuilt.as_ref()).expect("data");
    let rms = (data
        .identification
        .iter()
        .map(|s| (s.measured - rebuilt.position(&p.si(), &s.obs)).norm_squared())
        .sum::<f64>()
        / data.identification.len() as f64)
        .sqrt()
        * 1e3;
    approx::assert_relative_eq!(rms, report.after.identification.rms_mm, max_relative = 1e-6);

    // Without the description the file names an unknown model, and says what is missing.
    let mut bare = back.clone();
    bare.robot = None;
    let err = model_from_calibration(&bare).err().expect("unknown model");
    assert!(err.contains("robot"), "{err}");
}

/// A serial robot's observability: the candidates are the campaign's own poses.
#[test]
fn serial_observability_proposes_from_the_campaigns_poses() {
    use kinematics::workflow::{observability_report, ObservabilityRequest};
    let m = builtin("ur5").unwrap();
    let spec = SimulationSpec {
        identification_poses_deg: random_poses(200, 6, 41),
        reference_poses_deg: vec![],
        encoder_noise_deg: vec![0.0; 6],
        ..SimulationSpec::paragrip(vec![], 6)
    };
    let c = simulate(&m, &ParameterSet::nominal(m.parameters()).si(), &spec).unwrap();
    let start = ParameterSet::nominal(m.parameters());
    let req = ObservabilityRequest {
        select: Some(30),
        ..Default::default()
    };
    let r = observability_report(&m, &start, Some((&c, None, "sim")), &req).expect("report");
    assert!(r.boundary.is_none());
    assert_eq!(r.candidates, 200);
    assert_eq!(r.proposed.poses_deg.len(), 30);
    assert_eq!(r.proposed.observability.rank, 25);
    // Every proposed pose is one of the campaign's.
    for q in &r.proposed.poses_deg {
        assert!(r
            .current
            .poses_deg
            .iter()
            .any(|c| c.iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-9)));
    }
    // The chosen 30 beat 30 poses taken in file order (O1 per pose, eq. 4.57).
    let first: Vec<Observation> = r.current.poses_deg[..30]
        .iter()
        .map(|q| obs_deg(q))
        .collect();
    let cols = start.free_indices();
    let o = kinematics::observability::observability(&m, &start.si(), &first, &cols);
    assert!(r.proposed.observability.indices.o1 > o.indices.o1);
    // Without a campaign there is nothing to choose from, and the error says so.
    let err = observability_report(&m, &start, None, &req).unwrap_err();
    assert!(err.contains("no workspace"), "{err}");
}

/// Joint compliance times gravity torque on a serial chain: the torque shapes are those of
/// unit masses downstream of each axis (zero about the vertical base axis), the Jacobian of
/// the effect's parameters matches finite differences, and a UR5 truth that sags this way is
/// diagnosed as `joint_gravity`.
#[test]
fn joint_gravity_is_found_on_a_serial_chain_that_sags() {
    use kinematics::diagnose::DiagnoseOptions;
    use kinematics::effects::{gravity_torque_shapes, Augmented, Effect};
    use kinematics::runner::Sequential;
    use kinematics::workflow::diagnose_campaign;

    let m = builtin("ur5").unwrap();
    // Upright (all joints 0 but the shoulder lifted): no torque about the vertical axis 1.
    let q: Vec<f64> = [10.0f64, -60.0, 45.0, -30.0, 80.0, 0.0]
        .iter()
        .map(|d| d.to_radians())
        .collect();
    let tau = gravity_torque_shapes(&m, &q);
    assert_eq!(tau.len(), 6);
    assert!(tau[0].abs() < 1e-9, "vertical axis: {}", tau[0]);
    assert!(tau[1].abs() > 5.0, "shoulder: {}", tau[1]);

    let model = Augmented::new_on(&m, vec![Effect::JointGravity]).unwrap();
    let mut truth = ParameterSet::nominal(model.parameters());
    let geometry = random_truth(m.parameters(), 3);
    for (i, v) in geometry.values.iter().enumerate() {
        truth.values[i] = *v;
    }
    truth.set("joint_gravity.c_q2", 3.0).unwrap();
    truth.set("joint_gravity.c_q3", 4.0).unwrap();
    // Finite differences of the effect's columns.
    let p = truth.si();
    let obs = Observation::from_joints(q.clone());
    let cols: Vec<usize> = (m.parameters().len()..model.parameters().len()).collect();
    let (_, jac) = model.position_jacobian(&p, &obs, &cols);
    for (k, &c) in cols.iter().enumerate() {
        let fd = fd_column(&model, &p, &obs, c, 1e-7);
        approx::assert_abs_diff_eq!(jac.column(k).into_owned(), fd, epsilon = 1e-8);
    }

    let spec = SimulationSpec {
        identification_poses_deg: random_poses(150, 6, 51),
        reference_poses_deg: vec![],
        cmm_noise_mm: [0.01; 3],
        encoder_noise_deg: vec![0.0; 6],
        repeatability_deg: 0.0,
        ..SimulationSpec::paragrip(vec![], 8)
    };
    let c = simulate(&model, &truth.si(), &spec).expect("simulate");
    let start = ParameterSet::nominal(m.parameters());
    let opts = DiagnoseOptions {
        cmm_noise_mm: Some(0.01),
        only: Some(vec![
            "joint_gravity".into(),
            "transmission_q2".into(),
            "scale_q3".into(),
        ]),
        ..Default::default()
    };
    let r = diagnose_campaign(&m, &start, &c, None, &opts, &Sequential).expect("diagnose");
    assert_eq!(
        r.effects.first().map(String::as_str),
        Some("joint_gravity"),
        "{:?}",
        r.effects
    );
    assert!(
        r.after.heldout.rms_mm < 0.5 * r.before.heldout.rms_mm,
        "held-out {} -> {}",
        r.before.heldout.rms_mm,
        r.after.heldout.rms_mm
    );
    // The effect is refused on the PARAGRIP arm, which has its own gravity model.
    let hybrid = kinematics::model_by_name("hybrid").unwrap();
    let samples = kinematics::dataset::arm_data(&c, None, &m)
        .unwrap()
        .identification;
    assert!(Effect::JointGravity
        .applicable(hybrid.name(), &samples)
        .unwrap_err()
        .contains("serial chains"));
}

/// A joint's axis (unit) and a point on it.
type AxisAt = (Vector3<f64>, Vector3<f64>);

/// Standard DH frames of a chain (written independently of the MDH code, like
/// [`standard_dh`]): each joint's axis and origin in the base frame (the z axis and origin
/// of the frame before it), and the flange's origin, in mm.
fn standard_dh_axes(rows: &[[f64; 4]], q_deg: &[f64]) -> (Vec<AxisAt>, Vector3<f64>) {
    let (axes, flange, _) = standard_dh_flange(rows, q_deg);
    (axes, flange)
}

/// [`standard_dh_axes`] and the flange's z axis (the tool axis).
fn standard_dh_flange(
    rows: &[[f64; 4]],
    q_deg: &[f64],
) -> (Vec<AxisAt>, Vector3<f64>, Vector3<f64>) {
    let mut t = Matrix4::identity();
    let mut axes = Vec::new();
    for (r, q) in rows.iter().zip(q_deg) {
        axes.push((
            Vector3::new(t[(0, 2)], t[(1, 2)], t[(2, 2)]),
            Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]),
        ));
        let (d, a, alpha) = (r[0], r[1], r[2].to_radians());
        let (st, ct) = (q + r[3]).to_radians().sin_cos();
        let (sa, ca) = alpha.sin_cos();
        #[rustfmt::skip]
        let m = Matrix4::new(
            ct, -st * ca, st * sa, a * ct,
            st, ct * ca, -ct * sa, a * st,
            0.0, sa, ca, d,
            0.0, 0.0, 0.0, 1.0,
        );
        t *= m;
    }
    (
        axes,
        Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]),
        Vector3::new(t[(0, 2)], t[(1, 2)], t[(2, 2)]),
    )
}

/// A UR10 that bends under a payload, simulated without the crate: a standard DH chain with
/// its lengths and offsets off nominal, joint compliances (rad/N m) that turn the links by
/// the payload's gravity torque about each axis, solved to equilibrium on the bent chain,
/// and 0.01 mm CMM noise. One row per pose, the payload cycling through `payloads_kg`;
/// `link_kg` are the masses of the links, lumped at the origin of each joint's frame (the
/// first at joint 2's), which bend the chain by their weight as well.
fn bending_ur10_campaign(
    compliance: &[f64; 6],
    link_kg: &[f64; 5],
    payloads_kg: &[f64],
    poses: usize,
    seed: u64,
) -> kinematics::campaign::Campaign {
    bending_ur10_campaign_under(
        -Vector3::z(),
        0.0,
        compliance,
        link_kg,
        payloads_kg,
        poses,
        seed,
    )
}

/// [`bending_ur10_campaign`] with gravity along `down` (unit) of the robot's base frame (a
/// robot on a wall measured in its own frame), and the payload's centre of mass `com_mm`
/// out along the tool axis from the flange.
fn bending_ur10_campaign_under(
    down: Vector3<f64>,
    com_mm: f64,
    compliance: &[f64; 6],
    link_kg: &[f64; 5],
    payloads_kg: &[f64],
    poses: usize,
    seed: u64,
) -> kinematics::campaign::Campaign {
    use rand_distr::{Distribution, Normal};
    let mut rng = StdRng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 0.01).unwrap();
    let mut rows = UR10_DH;
    // The robot's own geometry, fixed across campaigns (seeded apart from the poses).
    let mut geometry = StdRng::seed_from_u64(7);
    for r in rows.iter_mut() {
        r[0] += geometry.random_range(-0.5..0.5);
        r[1] += geometry.random_range(-0.5..0.5);
        r[2] += geometry.random_range(-0.03..0.03);
        r[3] += geometry.random_range(-0.05..0.05);
    }
    let mut text = String::from(
        "arm,pose,role,q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,x_mm,y_mm,z_mm,payload_kg\n",
    );
    for i in 0..poses {
        let q: Vec<f64> = (0..6).map(|_| rng.random_range(-160.0..160.0)).collect();
        let m = payloads_kg[i % payloads_kg.len()];
        let weight = |kg: f64| down * 9.80665 * kg;
        let mut link = q.clone();
        for _ in 0..6 {
            let (axes, tcp, tool_axis) = standard_dh_flange(&rows, &link);
            // Each load and the point it hangs at: the links' at the later joints' origins.
            let loads: Vec<(Vector3<f64>, f64)> = (1..6)
                .map(|j| (axes[j].1, link_kg[j - 1]))
                .chain(std::iter::once((tcp + tool_axis * com_mm, m)))
                .collect();
            for k in 0..6 {
                let (axis, origin) = axes[k];
                let torque_nm: f64 = loads
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j + 1 > k)
                    .map(|(_, (at, kg))| axis.dot(&((at - origin) * 1e-3).cross(&weight(*kg))))
                    .sum();
                link[k] = q[k] + (compliance[k] * torque_nm).to_degrees();
            }
        }
        let r = standard_dh(&rows, &link);
        let cells: Vec<String> = q.iter().map(|x| format!("{x:.6}")).collect();
        text += &format!(
            "ur10,P{i:03},identification,{},{:.5},{:.5},{:.5},{m}\n",
            cells.join(","),
            r.x + noise.sample(&mut rng),
            r.y + noise.sample(&mut rng),
            r.z + noise.sample(&mut rng),
        );
    }
    parse_campaign(&text).expect("campaign")
}

/// A payload on a serial chain: `joint_payload` (joint compliance times the payload's
/// gravity torque) is found on a UR10 that bends under 0, 5 and 10 kg, its compliances come
/// back, and it predicts another campaign of other poses under 7.5 and 12.5 kg; without it
/// the report says structure remains. With the links' own weight bending the same joints,
/// it is kept beside a self-weight effect. The truth is [`bending_ur10_campaign`], which
/// shares no code with the model fitted.
#[test]
fn joint_payload_is_found_on_a_serial_chain_under_a_payload() {
    use kinematics::diagnose::DiagnoseOptions;
    use kinematics::effects::{Augmented, Effect};
    use kinematics::runner::Sequential;
    use kinematics::workflow::diagnose_campaign;

    let m = flange(ur10_description());
    // Shoulder and elbow of a UR10-sized arm, rad/N m: 0.2 mm and 0.1 mm at full reach under
    // 10 kg. The wrist's compliance does not show at 0.1 m of lever.
    let compliance = [0.0, 1.5e-6, 2.0e-6, 0.0, 0.0, 0.0];
    let c = bending_ur10_campaign(&compliance, &[0.0; 5], &[0.0, 5.0, 10.0], 150, 61);

    // The effect's Jacobian against finite differences, on a pose with a payload.
    let model = Augmented::new_on(&m, vec![Effect::JointPayload]).unwrap();
    let mut p = ParameterSet::nominal(model.parameters());
    p.set("joint_payload.c_q2", 3.0).unwrap();
    let mut obs = obs_deg(&[10.0, -60.0, 45.0, -30.0, 80.0, 0.0]);
    obs.payload_kg = Some(8.0);
    let cols: Vec<usize> = (m.parameters().len()..model.parameters().len()).collect();
    let (_, jac) = model.position_jacobian(&p.si(), &obs, &cols);
    for (k, &col) in cols.iter().enumerate() {
        let fd = fd_column(&model, &p.si(), &obs, col, 1e-7);
        approx::assert_abs_diff_eq!(jac.column(k).into_owned(), fd, epsilon = 1e-8);
    }

    let start = ParameterSet::nominal(m.parameters());
    let opts = DiagnoseOptions {
        cmm_noise_mm: Some(0.01),
        encoder_noise_deg: Some(vec![0.0; 6]),
        only: Some(vec![
            "joint_payload".into(),
            "joint_gravity".into(),
            "transmission_q2".into(),
            "scale_q2".into(),
        ]),
        ..Default::default()
    };
    // Another campaign of other poses, under payloads the first did not have, in the same
    // instrument setup.
    let other = bending_ur10_campaign(&compliance, &[0.0; 5], &[7.5, 12.5], 60, 62);
    let samples = arm_data(&other, None, &m).unwrap().identification;
    let opts = DiagnoseOptions {
        validation: Some(kinematics::diagnose::Validation {
            name: "other".into(),
            setups: vec![samples],
            rebase: false,
        }),
        ..opts
    };
    let r = diagnose_campaign(&m, &start, &c, None, &opts, &Sequential).expect("diagnose");
    assert_eq!(r.effects, ["joint_payload"], "{:?}", r.steps);
    // A 3D noise of 0.01 mm per axis is 0.0173 mm rms; what is left is that within half
    // again (parameter scatter, the torques taken on the nominal chain), on the held-out
    // poses and on the other campaign.
    assert!(
        r.after.heldout.rms_mm < 1.5 * 0.0173,
        "{:?}",
        r.after.heldout
    );
    assert!(r.before.heldout.rms_mm > 3.0 * r.after.heldout.rms_mm);
    let v = r.validation.as_ref().expect("validation");
    assert!(v.after.rms_mm < 1.5 * 0.0173, "{v:?}");
    assert!(v.before.rms_mm > 3.0 * v.after.rms_mm, "{v:?}");
    // deg/kN m against rad/N m: 1.5e-6 rad/N m is 0.086 deg/kN m. The shoulder's compliance
    // is seen at every pose, within 5 %; the elbow's shares its torque's shape in part.
    let value = |r: &kinematics::diagnose::DiagnoseReport, name: &str| {
        let i = r
            .parameters
            .iter()
            .position(|q| q.name == name)
            .expect(name);
        r.parameters[i].value
    };
    let deg_per_knm = |c: f64| c.to_degrees() * 1e3;
    let (c2, c3) = (deg_per_knm(compliance[1]), deg_per_knm(compliance[2]));
    approx::assert_relative_eq!(value(&r, "joint_payload.c_q2"), c2, max_relative = 0.05);
    approx::assert_relative_eq!(value(&r, "joint_payload.c_q3"), c3, max_relative = 0.15);

    // Without it, the self-weight's shape takes what it can, and the report says that
    // structure remains: it does not call the payload's bending explained.
    let without = DiagnoseOptions {
        only: Some(vec![
            "joint_gravity".into(),
            "transmission_q2".into(),
            "scale_q2".into(),
        ]),
        ..opts.clone()
    };
    let w = diagnose_campaign(&m, &start, &c, None, &without, &Sequential).expect("diagnose");
    assert!(w.unexplained, "{:?}", w.effects);
    let wv = w.validation.as_ref().expect("validation");
    assert!(wv.after.rms_mm > 3.0 * v.after.rms_mm, "{wv:?}");

    // The links' weight (kg, lumped at the joints) bends the same joints beside the payload.
    let links = [0.0, 8.0, 4.0, 2.0, 1.0];
    let c = bending_ur10_campaign(&compliance, &links, &[0.0, 5.0, 10.0], 150, 63);
    let other = bending_ur10_campaign(&compliance, &links, &[7.5, 12.5], 60, 64);
    let opts = DiagnoseOptions {
        only: Some(vec![
            "joint_payload".into(),
            "joint_gravity".into(),
            "joint_gravity_masses".into(),
            "scale_q2".into(),
        ]),
        validation: Some(kinematics::diagnose::Validation {
            name: "other".into(),
            setups: vec![arm_data(&other, None, &m).unwrap().identification],
            rebase: false,
        }),
        ..opts
    };
    let r = diagnose_campaign(&m, &start, &c, None, &opts, &Sequential).expect("diagnose");
    assert!(
        r.effects.iter().any(|e| e == "joint_payload"),
        "{:?}",
        r.effects
    );
    assert!(
        r.effects.iter().any(|e| e.starts_with("joint_gravity")),
        "{:?}",
        r.effects
    );
    assert!(!r.unexplained, "{:?}", r.warnings);
    let v = r.validation.as_ref().expect("validation");
    assert!(v.after.rms_mm < 1.5 * 0.0173, "{v:?}");
    // The payload's compliance is the joint's own, whatever the links weigh.
    approx::assert_relative_eq!(value(&r, "joint_payload.c_q2"), c2, max_relative = 0.05);
}

/// A payload column with blank cells, here or in the validation campaign, is named with the
/// rows it lacks, not taken for an absent column or for an effect the other campaign
/// refutes, and `identify` says where its effect makes no correction.
#[test]
fn a_payload_column_with_blanks_is_named_where_it_matters() {
    use kinematics::diagnose::DiagnoseOptions;
    use kinematics::runner::Sequential;
    use kinematics::workflow::{
        diagnose, diagnose_campaign, identify, DiagnoseRequest, IdentifyRequest, Request,
        ValidationCampaign,
    };

    let compliance = [0.0, 1.5e-6, 2.0e-6, 0.0, 0.0, 0.0];
    let full = bending_ur10_campaign(&compliance, &[0.0; 5], &[0.0, 5.0, 10.0], 60, 71);
    let mut blanks = full.clone();
    for r in blanks.rows.iter_mut().skip(3).step_by(10) {
        r.payload_kg = None;
    }
    let m = flange(ur10_description());
    let start = ParameterSet::nominal(m.parameters());
    let opts = DiagnoseOptions {
        cmm_noise_mm: Some(0.01),
        encoder_noise_deg: Some(vec![0.0; 6]),
        only: Some(vec!["joint_payload".into()]),
        ..Default::default()
    };
    let r = diagnose_campaign(&m, &start, &blanks, None, &opts, &Sequential).unwrap();
    let reason = r
        .candidates
        .iter()
        .find(|c| c.effect == "joint_payload")
        .and_then(|c| c.reason.clone())
        .unwrap_or_default();
    assert_eq!(
        reason,
        "payload_kg (empty in 6 of 60 rows, the first pose P003 cycle 1): give every row a value"
    );

    // identify with the effect given takes a blank as no payload, and says so.
    let robot = serde_json::to_value(ur10_description()).unwrap();
    let zero = || 0.0;
    let id = IdentifyRequest::from_json(
        serde_json::json!({"robot": robot, "effects": ["joint_payload"]}),
    )
    .unwrap();
    let w = identify(&id, &blanks, &zero).unwrap().warnings;
    assert!(
        w.iter().any(|w| w.starts_with(
            "effect joint_payload: the campaign gives no payload_kg (empty in 6 of 60 rows"
        )),
        "{w:?}"
    );

    // A validation campaign without the column cannot confirm the effect: said as such.
    let mut bare = bending_ur10_campaign(&compliance, &[0.0; 5], &[7.5, 12.5], 30, 72);
    for r in bare.rows.iter_mut() {
        r.payload_kg = None;
    }
    let req = DiagnoseRequest::from_json(serde_json::json!({
        "robot": robot, "only": ["joint_payload"], "cmm_noise_mm": 0.01,
        "encoder_noise_deg": 0, "validate_same_setup": true,
    }))
    .unwrap();
    let v = Some(ValidationCampaign {
        name: "other.csv",
        campaign: &bare,
    });
    let r = diagnose(&req, &full, v, &Sequential, &zero).unwrap();
    assert!(
        r.warnings.iter().any(|w| w
            == "the validation campaign other.csv gives no payload_kg: joint_payload makes no \
                correction there, so it cannot confirm it"),
        "{:?}",
        r.warnings
    );
}

/// `diagnose --only joint_payload` (0.01 mm CMM noise, exact encoders) of `c` on the UR10's
/// flange (no tool) with the robot file changed by `edit`, validated on `other` in the same
/// setup when given.
fn diagnose_payload_on_flange_ur10(
    c: &kinematics::campaign::Campaign,
    other: Option<&kinematics::campaign::Campaign>,
    edit: impl Fn(&mut kinematics::mdh::RobotDescription),
) -> kinematics::diagnose::DiagnoseReport {
    let mut desc = ur10_description();
    desc.tool_mm = [0.0; 3];
    edit(&mut desc);
    let m = MdhModel::new(desc).unwrap();
    let opts = kinematics::diagnose::DiagnoseOptions {
        cmm_noise_mm: Some(0.01),
        encoder_noise_deg: Some(vec![0.0; 6]),
        only: Some(vec!["joint_payload".into()]),
        validation: other.map(|o| kinematics::diagnose::Validation {
            name: "other".into(),
            setups: vec![arm_data(o, None, &m).unwrap().identification],
            rebase: false,
        }),
        ..Default::default()
    };
    let start = ParameterSet::nominal(m.parameters());
    kinematics::workflow::diagnose_campaign(
        &m,
        &start,
        c,
        None,
        &opts,
        &kinematics::runner::Sequential,
    )
    .unwrap()
}

/// A UR10 on a wall, measured in its own base frame: gravity is along -x there. The robot
/// file's `gravity` says so, and `joint_payload` then predicts the other campaign to the
/// noise; with gravity left at -z its torque shapes are wrong, and the other campaign is
/// missed by several times the noise.
#[test]
fn a_robot_on_a_wall_gives_its_gravity_in_the_robot_file() {
    let compliance = [0.0, 1.5e-6, 2.0e-6, 0.0, 0.0, 0.0];
    let down = -Vector3::x();
    let c = bending_ur10_campaign_under(
        down,
        0.0,
        &compliance,
        &[0.0; 5],
        &[0.0, 5.0, 10.0],
        150,
        81,
    );
    let other =
        bending_ur10_campaign_under(down, 0.0, &compliance, &[0.0; 5], &[7.5, 12.5], 60, 82);
    let run = |gravity: Option<[f64; 3]>| {
        diagnose_payload_on_flange_ur10(&c, Some(&other), |d| d.gravity = gravity)
    };
    let wall = run(Some([-2.0, 0.0, 0.0]));
    let level = run(None);
    let rms =
        |r: &kinematics::diagnose::DiagnoseReport| r.validation.as_ref().unwrap().after.rms_mm;
    eprintln!(
        "validation rms: gravity given {:.4} mm, left at -z {:.4} mm",
        rms(&wall),
        rms(&level)
    );
    assert_eq!(wall.effects, ["joint_payload"]);
    assert!(rms(&wall) < 1.5 * 0.0173, "{}", rms(&wall));
    assert!(rms(&level) > 2.0 * rms(&wall), "{}", rms(&level));
    // A gravity that is no direction is refused, naming the field.
    let mut desc = ur10_description();
    desc.gravity = Some([0.0, 0.0, 0.0]);
    let Err(err) = MdhModel::new(desc) else {
        panic!("a zero gravity is refused");
    };
    let err = err.to_string();
    assert!(
        err.contains("gravity [0.0, 0.0, 0.0] is not a direction"),
        "{err}"
    );
}

/// The same wall, the robot file silent on gravity, the whole library and the links'
/// self-weight too: nothing along -z fits, the report says `unexplained`, and names gravity
/// along -x as fitting far better. Given in the robot file, or with the robot level, no
/// such warning.
#[test]
fn a_wall_robot_without_gravity_in_its_file_is_told_where_gravity_fits() {
    let compliance = [0.0, 1.5e-6, 2.0e-6, 0.0, 0.0, 0.0];
    let links = [8.0, 4.0, 2.0, 1.0, 0.0];
    let run = |down: Vector3<f64>, gravity: Option<[f64; 3]>| {
        let c =
            bending_ur10_campaign_under(down, 0.0, &compliance, &links, &[0.0, 5.0, 10.0], 150, 83);
        let mut desc = ur10_description();
        desc.tool_mm = [0.0; 3];
        desc.gravity = gravity;
        let m = MdhModel::new(desc).unwrap();
        let opts = kinematics::diagnose::DiagnoseOptions {
            cmm_noise_mm: Some(0.01),
            encoder_noise_deg: Some(vec![0.0; 6]),
            ..Default::default()
        };
        let start = ParameterSet::nominal(m.parameters());
        kinematics::workflow::diagnose_campaign(
            &m,
            &start,
            &c,
            None,
            &opts,
            &kinematics::runner::Sequential,
        )
        .unwrap()
    };
    let hint = |r: &kinematics::diagnose::DiagnoseReport| {
        r.warnings
            .iter()
            .find(|w| w.contains("gravity may not be along -z"))
            .cloned()
    };
    for (down, name) in [(-Vector3::x(), "-x"), (Vector3::y(), "+y")] {
        let silent = run(down, None);
        eprintln!(
            "kept {:?}, unexplained {}",
            silent.effects, silent.unexplained
        );
        let said = hint(&silent).expect("the wall is named");
        eprintln!("{said}");
        assert!(silent.unexplained);
        assert!(
            said.contains(&format!("with gravity along {name} fit")),
            "{said}"
        );
        assert!(said.contains("`gravity` in the robot file"), "{said}");
    }
    let given = run(-Vector3::x(), Some([-1.0, 0.0, 0.0]));
    eprintln!(
        "given: kept {:?}, unexplained {}",
        given.effects, given.unexplained
    );
    assert_eq!(hint(&given), None);
    let level = run(-Vector3::z(), None);
    eprintln!(
        "level: kept {:?}, unexplained {}",
        level.effects, level.unexplained
    );
    assert_eq!(hint(&level), None);
}

/// A payload held 100 mm out along the tool axis: with the robot file's `payload_com_mm`
/// the compliances come back as with the load at the TCP; left at the TCP, the fit still
/// reaches the noise but the wrist's compliance comes out biased (the outside check's case:
/// 29 to 44 % high).
#[test]
fn the_payloads_centre_of_mass_is_given_in_the_robot_file() {
    let compliance = [0.0, 1.5e-6, 2.0e-6, 0.0, 5.0e-5, 0.0];
    let c = bending_ur10_campaign_under(
        -Vector3::z(),
        100.0,
        &compliance,
        &[0.0; 5],
        &[0.0, 5.0, 10.0],
        150,
        91,
    );
    let run = |com: Option<[f64; 3]>| {
        diagnose_payload_on_flange_ur10(&c, None, |d| d.payload_com_mm = com)
    };
    let value = |r: &kinematics::diagnose::DiagnoseReport, name: &str| {
        r.parameters
            .iter()
            .find(|q| q.name == name)
            .map(|q| q.value)
            .unwrap()
    };
    let deg_per_knm = |c: f64| c.to_degrees() * 1e3;
    let given = run(Some([0.0, 0.0, 100.0]));
    let at_tcp = run(None);
    for r in [&given, &at_tcp] {
        eprintln!(
            "c_q2 {:.4} c_q3 {:.4} c_q5 {:.4} (truth {:.4} {:.4} {:.4}), held-out {:.4} mm",
            value(r, "joint_payload.c_q2"),
            value(r, "joint_payload.c_q3"),
            value(r, "joint_payload.c_q5"),
            deg_per_knm(compliance[1]),
            deg_per_knm(compliance[2]),
            deg_per_knm(compliance[4]),
            r.after.heldout.rms_mm
        );
    }
    assert_eq!(given.effects, ["joint_payload"]);
    for (k, tol) in [(1, 0.05), (2, 0.15), (4, 0.10)] {
        let name = format!("joint_payload.c_q{}", k + 1);
        approx::assert_relative_eq!(
            value(&given, &name),
            deg_per_knm(compliance[k]),
            max_relative = tol
        );
    }
    let bias = value(&at_tcp, "joint_payload.c_q5") / deg_per_knm(compliance[4]) - 1.0;
    assert!(bias.abs() > 0.2, "at the TCP, c_q5 off by {bias}");
    // Held sideways, the load turns joint 6, whose axis runs through the TCP: that cannot be
    // seen, and the compliance stays fixed instead of taking a wild value (the outside
    // check's -9086 +- 4353 deg/kN m).
    let sideways = run(Some([80.0, 0.0, 0.0]));
    let c6 = sideways
        .parameters
        .iter()
        .find(|q| q.name == "joint_payload.c_q6")
        .unwrap();
    assert!(!c6.free && c6.value == 0.0, "{c6:?}");
    // A centre of mass on the wrong side bends the wrist the wrong way: said.
    let wrong = run(Some([0.0, 0.0, -100.0]));
    assert!(
        wrong
            .warnings
            .iter()
            .any(|w| w.contains("is a negative compliance")),
        "{:?} {:?}",
        wrong.warnings,
        wrong
            .parameters
            .iter()
            .filter(|q| q.name.starts_with("joint_payload"))
            .collect::<Vec<_>>()
    );
}
