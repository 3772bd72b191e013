//! Exports read back by independent readers: the URDF by the `urdf-rs` parser with the
//! chain composed here from the URDF specification's rpy rule, the UR kinematics YAML by
//! `yaml-rust2` with the chain rebuilt the way `ur_description`'s `ur_macro.xacro` does.
//! Neither path uses Paracal's chain code; both must give Paracal's TCP at 1,000 random
//! joint vectors to 1e-6 mm (issue 17).

use kinematics::export::{export, ExportFormat};
use kinematics::mdh::{self, MdhJoint, MdhModel, RobotDescription};
use kinematics::report::{CalibrationFile, ParameterReport};
use kinematics::{Model, ParameterSet};
use nalgebra::{Matrix3, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// 1e-6 mm, in m.
const TCP_TOL_M: f64 = 1e-9;

/// A robot file of one's own: four joints, two of them parallel (Hayati's beta free), a
/// joint offset, a base away from the origin and a tool off the last axis.
fn own_robot() -> RobotDescription {
    RobotDescription {
        name: "scara-like".into(),
        source: "test".into(),
        joints: vec![
            MdhJoint {
                a_mm: 0.0,
                alpha_deg: 0.0,
                d_mm: 350.0,
                theta_deg: 10.0,
                beta: None,
            },
            MdhJoint {
                a_mm: 400.0,
                alpha_deg: 0.0,
                d_mm: 0.0,
                theta_deg: 0.0,
                beta: None,
            },
            MdhJoint {
                a_mm: 300.0,
                alpha_deg: 90.0,
                d_mm: 40.0,
                theta_deg: -30.0,
                beta: None,
            },
            MdhJoint {
                a_mm: 20.0,
                alpha_deg: -90.0,
                d_mm: 100.0,
                theta_deg: 0.0,
                beta: None,
            },
        ],
        base: [120.0, -80.0, 30.0, 1.0, -2.0, 30.0],
        tool_mm: [15.0, -5.0, 60.0],
        joint_names: vec![
            "waist".into(),
            "shoulder".into(),
            "elbow".into(),
            "wrist".into(),
        ],
        encoder_noise_deg: vec![],
        fixed: vec![],
        free: vec![],
        gravity: None,
        payload_com_mm: None,
    }
}

/// A calibration of `model` with every parameter moved by a few times its typical
/// deviation (free or not: the export must carry them all).
fn calibration(model: &MdhModel, custom: bool, seed: u64) -> (CalibrationFile, ParameterSet) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut set = ParameterSet::nominal(model.parameters());
    for (i, s) in model.parameters().iter().enumerate() {
        set.values[i] = rng.random_range(-3.0..3.0) * s.typical;
    }
    let file = CalibrationFile {
        model: model.name().to_string(),
        level: Some(2),
        effects: vec![],
        effect_specs: vec![],
        parameters: model
            .parameters()
            .iter()
            .zip(&set.values)
            .map(|(s, v)| ParameterReport {
                name: s.name.clone(),
                unit: s.unit,
                value: *v,
                std: None,
                free: s.free_by_default,
            })
            .collect(),
        robot: custom.then(|| model.description().clone()),
    };
    (file, set)
}

fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}
fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}
fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}
/// URDF specification: rpy are fixed-axis rotations about x, then y, then z.
fn from_rpy(r: f64, p: f64, y: f64) -> Matrix3<f64> {
    rot_z(y) * rot_y(p) * rot_x(r)
}
/// Rotation by `a` about a unit axis (Rodrigues), for a URDF joint's `<axis>`.
fn about(axis: Vector3<f64>, a: f64) -> Matrix3<f64> {
    let k = axis.normalize();
    let kx = Matrix3::new(0.0, -k.z, k.y, k.z, 0.0, -k.x, -k.y, k.x, 0.0);
    Matrix3::identity() + kx * a.sin() + kx * kx * (1.0 - a.cos())
}

/// The TCP of a parsed URDF: the chain from `measurement_frame` to `tcp`, each joint's
/// origin then its rotation about its axis by the joint's angle (in chain order).
fn urdf_tcp(robot: &urdf_rs::Robot, q: &[f64]) -> Vector3<f64> {
    let mut link = "measurement_frame".to_string();
    let mut rot = Matrix3::identity();
    let mut org = Vector3::zeros();
    let mut k = 0;
    while link != "tcp" {
        let j = robot
            .joints
            .iter()
            .find(|j| j.parent.link == link)
            .expect("a joint leaves every link up to the tcp");
        let xyz = Vector3::new(j.origin.xyz[0], j.origin.xyz[1], j.origin.xyz[2]);
        org += rot * xyz;
        rot *= from_rpy(j.origin.rpy[0], j.origin.rpy[1], j.origin.rpy[2]);
        match j.joint_type {
            urdf_rs::JointType::Fixed => {}
            urdf_rs::JointType::Continuous | urdf_rs::JointType::Revolute => {
                let axis = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
                rot *= about(axis, q[k]);
                k += 1;
            }
            ref other => panic!("unexpected joint type {other:?}"),
        }
        link = j.child.link.clone();
    }
    assert_eq!(k, q.len(), "one moving joint per joint reading");
    org
}

fn random_q(rng: &mut StdRng, n: usize) -> Vec<f64> {
    (0..n)
        .map(|_| rng.random_range(-std::f64::consts::PI..std::f64::consts::PI))
        .collect()
}

#[test]
fn the_urdf_gives_paracals_tcp_for_every_robot() {
    let robots: Vec<(MdhModel, bool)> = vec![
        (mdh::builtin("ur5").unwrap(), false),
        (mdh::builtin("ur10").unwrap(), false),
        (mdh::builtin("wam").unwrap(), false),
        (MdhModel::new(own_robot()).unwrap(), true),
    ];
    for (seed, (model, custom)) in robots.iter().enumerate() {
        let (file, set) = calibration(model, *custom, 40 + seed as u64);
        let out = export(&file, ExportFormat::Urdf, "test calibration").unwrap();
        assert!(
            out.text.contains("test calibration"),
            "the export names its calibration"
        );
        let robot = urdf_rs::read_from_string(&out.text)
            .unwrap_or_else(|e| panic!("{}: not a URDF: {e}\n{}", model.name(), out.text));
        let p = set.si();
        let mut rng = StdRng::seed_from_u64(7 + seed as u64);
        let mut worst: f64 = 0.0;
        for _ in 0..1000 {
            let q = random_q(&mut rng, model.joint_count());
            let there = urdf_tcp(&robot, &q);
            let here = model.tcp(&p, &q);
            worst = worst.max((there - here).norm());
        }
        eprintln!(
            "{}: URDF TCP at most {:.2e} mm off Paracal's",
            model.name(),
            worst * 1e3
        );
        assert!(
            worst < TCP_TOL_M,
            "{}: URDF TCP {:.3e} mm off Paracal's",
            model.name(),
            worst * 1e3
        );
        if *custom {
            assert!(
                out.text.contains("name=\"waist\""),
                "joints keep the robot's names"
            );
        }
    }
}

/// The chain `ur_macro.xacro` builds from a kinematics file, from `base_link_inertia` (the
/// UR Base frame) to `wrist_3_link`, and the tool point in `wrist_3_link`.
fn ur_yaml_tcp(doc: &yaml_rust2::Yaml, q: &[f64], tool: Vector3<f64>) -> Vector3<f64> {
    let mut rot = Matrix3::identity();
    let mut org = Vector3::zeros();
    for (k, seg) in [
        "shoulder",
        "upper_arm",
        "forearm",
        "wrist_1",
        "wrist_2",
        "wrist_3",
    ]
    .iter()
    .enumerate()
    {
        let e = &doc["kinematics"][*seg];
        let f = |key: &str| {
            e[key]
                .as_f64()
                .or_else(|| e[key].as_i64().map(|i| i as f64))
                .unwrap_or_else(|| panic!("{seg}.{key} missing"))
        };
        org += rot * Vector3::new(f("x"), f("y"), f("z"));
        rot *= from_rpy(f("roll"), f("pitch"), f("yaw"));
        rot *= rot_z(q[k]);
    }
    org + rot * tool
}

#[test]
fn the_ur_kinematics_file_gives_paracals_tcp() {
    for (seed, name) in ["ur5", "ur10"].iter().enumerate() {
        let model = mdh::builtin(name).unwrap();
        let (mut file, mut set) = calibration(&model, false, 60 + seed as u64);
        // A kinematics file holds the robot without its place in the measurement frame:
        // compared in the robot's base frame.
        for p in file
            .parameters
            .iter_mut()
            .filter(|p| p.name.starts_with("base."))
        {
            p.value = 0.0;
        }
        for (i, s) in model.parameters().iter().enumerate() {
            if s.name.starts_with("base.") {
                set.values[i] = 0.0;
            }
        }
        let out = export(&file, ExportFormat::UrKinematics, "test calibration").unwrap();
        let docs = yaml_rust2::YamlLoader::load_from_str(&out.text).unwrap();
        let doc = &docs[0];
        assert!(doc["kinematics"]["hash"].as_str().is_some());
        assert!(
            out.warnings.iter().any(|w| w.contains("tool point")),
            "the tool point is said to be outside the file"
        );
        let value = |n: &str| file.parameters.iter().find(|p| p.name == n).unwrap().value;
        let desc = model.description();
        let tool = Vector3::new(
            desc.tool_mm[0] + value("tool.x"),
            desc.tool_mm[1] + value("tool.y"),
            desc.tool_mm[2] + value("tool.z"),
        ) * 1e-3;
        let p = set.si();
        let mut rng = StdRng::seed_from_u64(3 + seed as u64);
        let mut worst: f64 = 0.0;
        for _ in 0..1000 {
            let q = random_q(&mut rng, 6);
            worst = worst.max((ur_yaml_tcp(doc, &q, tool) - model.tcp(&p, &q)).norm());
        }
        eprintln!(
            "{name}: UR kinematics TCP at most {:.2e} mm off Paracal's",
            worst * 1e3
        );
        assert!(
            worst < TCP_TOL_M,
            "{name}: UR file TCP {:.3e} mm off Paracal's",
            worst * 1e3
        );
    }
}

/// The nominal UR10 exported is Universal Robots' own default file
/// (`Universal_Robots_ROS2_Description/config/ur10/default_kinematics.yaml`), segment by
/// segment as transforms (the rpy triples differ where a rotation has two spellings: UR
/// writes wrist_3 as (pi/2, pi, pi), the same rotation as (-pi/2, 0, 0)). UR rounds pi/2
/// to 1.570796327, so the rotations agree to 1e-9.
#[test]
#[allow(clippy::approx_constant)] // UR's file writes pi/2 rounded: its values, verbatim.
fn the_nominal_ur10_is_universal_robots_default_file() {
    let model = mdh::builtin("ur10").unwrap();
    let mut file = calibration(&model, false, 1).0;
    for p in file.parameters.iter_mut() {
        p.value = 0.0;
    }
    let out = export(&file, ExportFormat::UrKinematics, "nominal").unwrap();
    let doc = &yaml_rust2::YamlLoader::load_from_str(&out.text).unwrap()[0];
    let ur: [[f64; 6]; 6] = [
        [0.0, 0.0, 0.1273, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.570796327, 0.0, 0.0],
        [-0.612, 0.0, 0.0, 0.0, 0.0, 0.0],
        [-0.5723, 0.0, 0.163941, 0.0, 0.0, 0.0],
        [0.0, -0.1157, -2.373046667922381e-11, 1.570796327, 0.0, 0.0],
        [
            0.0,
            0.0922,
            -1.891053610911353e-11,
            1.570796326589793,
            std::f64::consts::PI,
            std::f64::consts::PI,
        ],
    ];
    for (seg, u) in [
        "shoulder",
        "upper_arm",
        "forearm",
        "wrist_1",
        "wrist_2",
        "wrist_3",
    ]
    .iter()
    .zip(ur)
    {
        let e = &doc["kinematics"][*seg];
        let f = |k: &str| {
            e[k].as_f64()
                .or_else(|| e[k].as_i64().map(|i| i as f64))
                .unwrap()
        };
        let ours = Vector3::new(f("x"), f("y"), f("z"));
        assert!(
            (ours - Vector3::new(u[0], u[1], u[2])).norm() < 1e-9,
            "{seg}: {ours:?} against UR's {u:?}"
        );
        let r = from_rpy(f("roll"), f("pitch"), f("yaw"));
        let theirs = from_rpy(u[3], u[4], u[5]);
        assert!((r - theirs).norm() < 1e-8, "{seg}: rotation differs");
    }
}

#[test]
fn effects_and_setups_are_warned_and_written_beside() {
    let model = mdh::builtin("ur10").unwrap();
    let (mut file, _) = calibration(&model, false, 5);
    file.effects = vec![kinematics::report::EffectEntry::Name(
        "joint_gravity".into(),
    )];
    let aug = kinematics::workflow::model_from_calibration(&file).unwrap();
    for s in aug.parameters().iter().skip(model.parameters().len()) {
        file.parameters.push(ParameterReport {
            name: s.name.clone(),
            unit: s.unit,
            value: 0.25,
            std: None,
            free: true,
        });
    }
    let urdf = export(&file, ExportFormat::Urdf, "job 7").unwrap();
    let w = urdf
        .warnings
        .iter()
        .find(|w| w.contains("joint_gravity"))
        .expect("the effect is warned about");
    assert!(w.contains("0.25"), "with its parameter values: {w}");
    assert!(urdf.text.contains("<!-- warning: effect joint_gravity"));
    let table = export(&file, ExportFormat::TableJson, "job 7").unwrap();
    let v: serde_json::Value = serde_json::from_str(&table.text).unwrap();
    let n = v["parameters"].as_array().unwrap().len();
    assert_eq!(n, file.parameters.len(), "a table keeps every parameter");
    assert_eq!(v["source"], "job 7");
    // The absolute MDH entry is the nominal plus the identified deviation.
    let a2 = file
        .parameters
        .iter()
        .find(|p| p.name == "j3.a")
        .unwrap()
        .value;
    let row = &v["mdh"]["joints"][2];
    assert!((row["a_mm"].as_f64().unwrap() - (-612.0 + a2)).abs() < 1e-12);
    let csv = export(&file, ExportFormat::TableCsv, "job 7").unwrap();
    assert_eq!(csv.text.lines().count(), 2 + file.parameters.len());
    assert!(csv.text.starts_with("# Paracal calibration from job 7"));
}

#[test]
fn a_paragrip_calibration_exports_as_a_table_only() {
    let hybrid = kinematics::model_by_name("hybrid").unwrap();
    let file = CalibrationFile {
        model: "hybrid".into(),
        level: Some(2),
        effects: vec![],
        effect_specs: vec![],
        parameters: hybrid
            .parameters()
            .iter()
            .map(|s| ParameterReport {
                name: s.name.clone(),
                unit: s.unit,
                value: 0.1,
                std: Some(0.01),
                free: true,
            })
            .collect(),
        robot: None,
    };
    let err = export(&file, ExportFormat::Urdf, "x").unwrap_err();
    assert!(
        err.contains("serial robot") && err.contains("export table"),
        "{err}"
    );
    let csv = export(&file, ExportFormat::TableCsv, "x").unwrap();
    assert!(
        csv.text.contains("\ndphi0,deg,0.1,0.01,true,,,"),
        "{}",
        csv.text
    );
}

#[test]
fn rpy_round_trips_near_gimbal_lock() {
    for (r, p, y) in [
        (0.3, std::f64::consts::FRAC_PI_2, 0.0),
        (-1.0, -std::f64::consts::FRAC_PI_2, 0.0),
        (0.2, 1.2, -2.9),
        (3.1, -0.4, 1.7),
    ] {
        let m = from_rpy(r, p, y);
        let [a, b, c] = kinematics::export::rpy(&m);
        assert!((from_rpy(a, b, c) - m).norm() < 1e-12, "({r}, {p}, {y})");
    }
}
