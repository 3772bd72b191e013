//! Instrument setups (`setup` column, `kinematics::setups`): the frame model's Jacobian
//! against finite differences, the reader's rules for `setup` and `sx_mm`..`sz_mm`, and the
//! round trip: one arm measured from two setups whose second frame the truth moves, the
//! robot's parameters and that frame recovered, evaluation and diagnosis across setups.

use approx::assert_abs_diff_eq;
use kinematics::campaign::{parse_campaign, write_campaign, Campaign};
use kinematics::model::fd_column;
use kinematics::paragrip::{boundary_poses_deg, Workspace};
use kinematics::setups::SetupFrames;
use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
use kinematics::workflow::{
    diagnose, evaluate, identify, DiagnoseRequest, EvaluateRequest, IdentifyRequest, Request,
    WorkflowError,
};
use kinematics::{Model, Observation, ParameterSet};
use nalgebra::{Matrix3, Vector3};
use serde_json::json;

#[test]
fn the_setup_frame_jacobian_matches_finite_differences() {
    let labels = vec!["A".to_string(), "B".to_string(), "C".to_string()];
    let m = SetupFrames::new(kinematics::model_by_name("ur5").unwrap(), labels).unwrap();
    let mut set = ParameterSet::nominal(m.parameters());
    for (i, v) in set.values.iter_mut().enumerate() {
        *v += 0.01 * ((i * 7 % 11) as f64 - 5.0);
    }
    let p = set.si();
    let cols: Vec<usize> = (0..p.len()).collect();
    for setup in 0..3 {
        let mut o = Observation::from_joints(vec![0.3, -1.1, 0.7, -0.4, 1.2, 0.2]);
        o.setup = setup;
        let (r, j) = m.position_jacobian(&p, &o, &cols);
        assert_abs_diff_eq!(r, m.position(&p, &o), epsilon = 1e-15);
        for &c in &cols {
            let fd = fd_column(&m, &p, &o, c, 1e-7);
            // Central differences of a smooth map: 1e-7 steps give about 1e-8 m per unit.
            assert_abs_diff_eq!(j.column(c).into_owned(), fd, epsilon = 1e-7);
        }
    }
    // The first setup is the model's own frame: no setup parameter moves it.
    let o = Observation::from_joints(vec![0.3, -1.1, 0.7, -0.4, 1.2, 0.2]);
    let (_, j) = m.position_jacobian(&p, &o, &cols);
    let nb = kinematics::model_by_name("ur5").unwrap().parameters().len();
    assert!(j.columns(nb, 12).iter().all(|x| *x == 0.0));
}

#[test]
fn the_reader_takes_setup_and_uncertainty_columns_by_the_spec() {
    let head = "arm,pose,role,phi0_deg,phi1_deg,phi4_deg,x_mm,y_mm,z_mm,setup,sx_mm,sy_mm,sz_mm";
    let text = format!(
        "{head}\n1,P1,identification,0,90,0,1,2,3,north,0.01,0.02,0.03\n\
         1,P2,identification,0,80,0,1,2,3,south,,,\n"
    );
    let c = parse_campaign(&text).unwrap();
    assert_eq!(c.rows[0].setup, "north");
    assert_eq!(c.rows[0].std_mm, [Some(0.01), Some(0.02), Some(0.03)]);
    assert_eq!(c.rows[1].std_mm, [None, None, None]);
    assert!(c.extra_columns.is_empty());
    assert_eq!(parse_campaign(&write_campaign(&c)).unwrap(), c);
    // An uncertainty must be positive; the error names line and column.
    let bad = format!("{head}\n1,P1,identification,0,90,0,1,2,3,north,0,0.02,0.03\n");
    let e = parse_campaign(&bad).unwrap_err();
    assert_eq!(e.len(), 1);
    assert_eq!(e[0].line, 2);
    assert_eq!(e[0].column.as_deref(), Some("sx_mm"));
    assert!(e[0].message.contains("> 0"), "{}", e[0].message);
}

/// An arm campaign of two setups: setup "east" measures with the instrument moved by a
/// known rigid transform, applied here to the measured positions (not through the model
/// being fitted).
fn two_setup_campaign(seed: u64) -> (Campaign, Matrix3<f64>, Vector3<f64>) {
    let model = kinematics::model_by_name("hybrid").unwrap();
    let truth = thesis_arm1("hybrid", model.parameters()).unwrap();
    let grid = Workspace::default().grid_deg(200);
    let west: Vec<Vec<f64>> = boundary_poses_deg(15).iter().map(|q| q.to_vec()).collect();
    let east: Vec<Vec<f64>> = grid
        .iter()
        .step_by(grid.len() / 15)
        .take(15)
        .map(|q| q.to_vec())
        .collect();
    let mut a = simulate(
        model.as_ref(),
        &truth.si(),
        &SimulationSpec::paragrip(west, seed),
    )
    .unwrap();
    let mut spec = SimulationSpec::paragrip(east, seed + 100);
    spec.reference_cycles = 0;
    let mut b = simulate(model.as_ref(), &truth.si(), &spec).unwrap();
    let rot = nalgebra::Rotation3::from_euler_angles(0.004, -0.003, 0.02).into_inner();
    let t = Vector3::new(12.0, -7.0, 3.0);
    for r in &mut a.rows {
        r.setup = "west".into();
        r.pose = format!("W{}", r.pose);
    }
    for r in &mut b.rows {
        r.setup = "east".into();
        r.pose = format!("E{}", r.pose);
        let x = rot * Vector3::from(r.position_mm) + t;
        r.position_mm = [x.x, x.y, x.z];
    }
    a.append(b).unwrap();
    // Through the file format, as a user's campaign would come.
    let c = parse_campaign(&write_campaign(&a)).unwrap();
    (c, rot, t)
}

#[test]
fn two_setups_share_the_robot_and_each_keeps_its_frame() {
    let (c, _, t) = two_setup_campaign(3);
    let zero = || 0.0;
    let r = identify(&IdentifyRequest::default(), &c, &zero).unwrap();
    let value = |n: &str| r.parameters.iter().find(|p| p.name == n).unwrap().value;
    // The second setup's frame: its translation found to 0.5 mm (the rotation about the
    // origin and the translation trade off a little), the robot's lengths as the thesis'.
    let found = Vector3::new(
        value("setup.east.x"),
        value("setup.east.y"),
        value("setup.east.z"),
    );
    assert!((found - t).norm() < 0.5, "{found} vs {t}");
    let model = kinematics::model_by_name("hybrid").unwrap();
    let truth = thesis_arm1("hybrid", model.parameters()).unwrap();
    for n in ["dl1", "dl2", "dl3"] {
        assert!((value(n) - truth.get(n).unwrap()).abs() < 0.05, "{n}");
    }
    assert!(
        r.identification.rms_mm < 0.06,
        "{}",
        r.identification.rms_mm
    );
    // Without the setup column the same rows fit badly: the frames differ.
    let mut one = c.clone();
    one.rows.iter_mut().for_each(|r| r.setup.clear());
    let r1 = identify(&IdentifyRequest::default(), &one, &zero).unwrap();
    assert!(r1.identification.rms_mm > 10.0 * r.identification.rms_mm);

    // The calibration evaluates on its own campaign with its frames, and needs rebase on a
    // campaign whose setups it has no frames of.
    let calib: kinematics::report::CalibrationFile =
        serde_json::from_value(serde_json::to_value(&r).unwrap()).unwrap();
    let e = evaluate(&calib, &c, &EvaluateRequest::default()).unwrap();
    assert_abs_diff_eq!(
        e.identification.rms_mm,
        r.identification.rms_mm,
        epsilon = 1e-9
    );
    assert!(
        !e.warnings.iter().any(|w| w.contains("nominal")),
        "{:?}",
        e.warnings
    );
    // What a file leaves to assumption is said: a parameter it lacks is taken as nominal,
    // and an effect whose column the campaign lacks makes no correction there.
    let mut short = calib.clone();
    short.parameters.retain(|p| p.name != "dl1");
    short.effects = vec![kinematics::report::EffectEntry::Name("thermal".into())];
    let mut cool = c.clone();
    cool.rows.iter_mut().for_each(|r| r.temp_c = None);
    let e = evaluate(&short, &cool, &EvaluateRequest::default()).unwrap();
    let said = |what: &str| e.warnings.iter().any(|w| w.contains(what));
    assert!(
        said("taken as nominal: dl1, thermal.alpha"),
        "{:?}",
        e.warnings
    );
    assert!(
        said("effect thermal: the campaign gives no temp_c"),
        "{:?}",
        e.warnings
    );
    let mut other = c.clone();
    other
        .rows
        .iter_mut()
        .for_each(|r| r.setup = r.setup.replace("east", "north"));
    let err = evaluate(&calib, &other, &EvaluateRequest::default()).unwrap_err();
    assert!(
        matches!(&err, WorkflowError::Field { field, .. } if field == "rebase"),
        "{err}"
    );
    let rebased = evaluate(
        &calib,
        &other,
        &EvaluateRequest::from_json(json!({"rebase": true})).unwrap(),
    )
    .unwrap();
    assert_eq!(rebased.rebase.as_ref().unwrap().parameters.len(), 12);
    assert!(rebased.identification.rms_mm < 0.06);
}

#[test]
fn a_setup_with_too_few_poses_is_refused_by_name() {
    let (mut c, _, _) = two_setup_campaign(4);
    let keep = ["EP01", "EP02", "EP03", "EP04"];
    c.rows
        .retain(|r| r.setup == "west" || keep.contains(&r.pose.as_str()));
    let err = identify(&IdentifyRequest::default(), &c, &|| 0.0).unwrap_err();
    assert!(
        matches!(&err, WorkflowError::Campaign(m) if m.starts_with("setup east: 4 identification poses")),
        "{err}"
    );
    // Rows with and without a label are ambiguous.
    let (mut c, _, _) = two_setup_campaign(4);
    c.rows[0].setup.clear();
    let err = identify(&IdentifyRequest::default(), &c, &|| 0.0).unwrap_err();
    assert!(err.to_string().contains("without a setup label"), "{err}");
}

#[test]
fn the_diagnosis_holds_out_whole_setups() {
    let (c, _, _) = two_setup_campaign(5);
    let req = DiagnoseRequest::from_json(json!({"only": ["drift", "backlash_phi1"]})).unwrap();
    let r = diagnose(&req, &c, None, &kinematics::runner::Sequential, &|| 0.0).unwrap();
    // Geometry and frames suffice: nothing added; each held-out setup, with only its
    // frame re-registered, is predicted within a few CMM noise levels.
    assert!(r.effects.is_empty(), "{:?}", r.effects);
    assert_eq!((r.folds_by.as_str(), r.folds), ("setup", 2));
    let heldout = r.before.heldout.rms_mm;
    assert!(heldout < 0.1, "held-out rms {heldout}");
    assert!(r.parameters.iter().any(|p| p.name == "setup.east.x"));
}

#[test]
fn the_rows_stated_uncertainty_is_the_noise_floor_without_repeated_cycles() {
    let model = kinematics::model_by_name("hybrid").unwrap();
    let truth = thesis_arm1("hybrid", model.parameters()).unwrap();
    let poses = Workspace::default()
        .random_deg(60, 9)
        .iter()
        .map(|q| q.to_vec())
        .collect();
    let mut spec = SimulationSpec::paragrip(poses, 9);
    spec.reference_cycles = 0;
    let mut c = simulate(model.as_ref(), &truth.si(), &spec).unwrap();
    // The simulated CMM noise is 0.02 mm per axis; the file says so.
    for r in &mut c.rows {
        r.std_mm = [Some(0.02); 3];
    }
    let c = parse_campaign(&write_campaign(&c)).unwrap();
    let req = DiagnoseRequest::from_json(json!({"only": ["drift"]})).unwrap();
    let r = diagnose(&req, &c, None, &kinematics::runner::Sequential, &|| 0.0).unwrap();
    assert_eq!(
        serde_json::to_value(r.noise_floor_source).unwrap(),
        json!("file std")
    );
    assert_abs_diff_eq!(r.cmm_noise_mm.unwrap(), 0.02, epsilon = 1e-12);
    assert!(!r.unexplained, "{:?}", r.warnings);
    // Stated ten times too small, the same residual is structure.
    let mut small = c.clone();
    for r in &mut small.rows {
        r.std_mm = [Some(0.002); 3];
    }
    let r = diagnose(&req, &small, None, &kinematics::runner::Sequential, &|| 0.0).unwrap();
    assert!(r.unexplained);
}

/// Two setups of 40 poses each from the independent simulator (`world.rs`), the second
/// setup's positions moved by a rigid motion; each setup's robot with or without a
/// transmission error of phi1 (0.03 / 0.02 deg, third order).
fn setups_from_the_world(west_has: bool, east_has: bool, seed: u64) -> Campaign {
    use super::world::{Design, TrueEffect, World};
    let world = |has: bool| {
        World::new(if has {
            vec![TrueEffect::Transmission {
                joint: 1,
                order: 3,
                a_deg: 0.03,
                b_deg: 0.02,
            }]
        } else {
            vec![]
        })
    };
    let read = |has: bool, seed: u64| {
        let poses = Workspace::default().random_deg(40, seed);
        parse_campaign(&world(has).campaign_csv(&poses, &[], Design::IsoCycles, seed)).unwrap()
    };
    let mut a = read(west_has, seed);
    let mut b = read(east_has, seed + 1);
    let rot = nalgebra::Rotation3::from_euler_angles(0.004, -0.003, 0.02);
    for r in &mut a.rows {
        r.setup = "west".into();
        r.pose = format!("W{}", r.pose);
    }
    for r in &mut b.rows {
        r.setup = "east".into();
        r.pose = format!("E{}", r.pose);
        let x = rot * Vector3::from(r.position_mm) + Vector3::new(12.0, -7.0, 3.0);
        r.position_mm = [x.x, x.y, x.z];
    }
    a.append(b).unwrap();
    parse_campaign(&write_campaign(&a)).unwrap()
}

/// An effect one setup's rows show is kept when the other setup's robot has it too, and
/// refused when it fits one setup only, although that setup alone keeps it. (Folds by pose
/// refuse the one-setup case as well, through the breadth and sign tests: this test does
/// not tell the two fold schemes apart; `folds_by` in the test above does.)
#[test]
fn an_effect_is_kept_only_when_it_predicts_the_other_setup() {
    let req = DiagnoseRequest::from_json(json!({"only": ["transmission_phi1"]})).unwrap();
    let run = |c: &Campaign| {
        diagnose(&req, c, None, &kinematics::runner::Sequential, &|| 0.0)
            .unwrap()
            .effects
    };
    let both = setups_from_the_world(true, true, 51);
    assert_eq!(run(&both), ["transmission_phi1"]);
    let one = setups_from_the_world(false, true, 51);
    assert!(run(&one).is_empty(), "{:?}", run(&one));
    let mut east_alone = one.clone();
    east_alone.rows.retain(|r| r.setup == "east");
    assert_eq!(run(&east_alone), ["transmission_phi1"]);
}
