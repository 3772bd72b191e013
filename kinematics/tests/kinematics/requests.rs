//! The workflow requests (`kinematics::workflow`): their fields, defaults, JSON forms and
//! errors, and that the request functions give what the lower-level steps give.

use kinematics::identify::{IdentifyOptions, Residual};
use kinematics::paragrip::boundary_poses_deg;
use kinematics::simulate::{simulate, thesis_arm1, SimulationSpec};
use kinematics::workflow::{
    identify, identify_campaign, DiagnoseRequest, EvaluateRequest, IdentifyRequest,
    ObservabilityRequest, Request, WorkflowError,
};
use kinematics::Model;
use serde_json::{json, Value};

/// The keys of a request's serialized default are its declared fields, all of them.
fn fields_match<R: Request>() {
    let v = serde_json::to_value(R::default()).unwrap();
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    let mut fields = R::FIELDS.to_vec();
    keys.sort_unstable();
    fields.sort_unstable();
    assert_eq!(keys, fields);
    // And the default reads back as itself, as does an empty object.
    let back: R = R::from_json(v.clone()).unwrap();
    assert_eq!(serde_json::to_value(back).unwrap(), v);
    let empty: R = R::from_json(json!({})).unwrap();
    assert_eq!(serde_json::to_value(empty).unwrap(), v);
}

#[test]
fn every_request_declares_exactly_its_serialized_fields() {
    fields_match::<IdentifyRequest>();
    fields_match::<DiagnoseRequest>();
    fields_match::<EvaluateRequest>();
    fields_match::<ObservabilityRequest>();
}

#[test]
fn the_observability_request_checks_its_numbers_and_its_model() {
    let bad = |v: Value| -> (String, String) {
        let req = ObservabilityRequest::from_json(v.clone()).unwrap();
        match req.check() {
            Err(WorkflowError::Field { field, message }) => (field, message),
            other => panic!(
                "{v}: expected a field error, got {:?}",
                other.map(|b| b.start)
            ),
        }
    };
    assert_eq!(bad(json!({"select": 0})).0, "select");
    assert_eq!(bad(json!({"candidates": 0})).0, "candidates");
    assert_eq!(bad(json!({"min_distance_mm": -1.0})).0, "min_distance_mm");
    assert_eq!(bad(json!({"model": "ur6"})).0, "model");
    assert_eq!(bad(json!({"fix": "dl9"})).0, "fix");
    let ok = ObservabilityRequest::from_json(json!({"model": "ur5", "select": 12})).unwrap();
    let built = ok.check().unwrap();
    assert_eq!(built.model.name(), "ur5");
}

fn field_error<R: Request + std::fmt::Debug>(v: Value) -> (String, String) {
    match R::from_json(v.clone()) {
        Err(WorkflowError::Field { field, message }) => (field, message),
        other => panic!("{v}: expected a field error, got {other:?}"),
    }
}

#[test]
fn a_wrong_value_names_its_field() {
    let (f, m) = field_error::<IdentifyRequest>(json!({"level": "two"}));
    assert_eq!(f, "level");
    assert!(m.contains("expected a whole number from 0 to 255"), "{m}");
    let (f, m) = field_error::<IdentifyRequest>(json!({"residual": "l3"}));
    assert_eq!(f, "residual");
    assert!(m.contains("'l3' is not one of l2, linf"), "{m}");
    let (_, m) = field_error::<IdentifyRequest>(json!({"modle": "hybrid"}));
    assert!(m.starts_with("unknown parameter(s) modle"), "{m}");
    let (f, _) = field_error::<DiagnoseRequest>(json!({"folds": -1}));
    assert_eq!(f, "folds");
    let (f, m) = field_error::<IdentifyRequest>(json!({"fix": 3}));
    assert_eq!(f, "fix");
    assert!(m.contains("list of names"), "{m}");
    // A nested robot description: the path inside it is in the message.
    let mut robot =
        serde_json::to_value(kinematics::mdh::builtin("ur5").unwrap().description()).unwrap();
    robot["joints"][2]["a"] = json!("far");
    let (f, m) = field_error::<IdentifyRequest>(json!({ "robot": robot }));
    assert_eq!(f, "robot");
    assert!(m.starts_with("robot.joints[2].a:"), "{m}");
}

/// The encoder noise of a request: one value for every joint or one per joint, from 0 to
/// 1 deg; a wrong count or value names the field; an effect of another kind of robot and a
/// transmission order in `only` are refused with what to give instead.
#[test]
fn the_encoder_noise_and_the_effects_of_a_request_are_checked_against_the_model() {
    let checked = |v: Value| DiagnoseRequest::from_json(v).unwrap().check();
    let (_, opts) = checked(json!({"encoder_noise_deg": [0]})).ok().unwrap();
    assert_eq!(opts.encoder_noise_deg, Some(vec![0.0; 3]));
    let (_, opts) = checked(json!({"encoder_noise_deg": [0.001, 0.002, 0.003]}))
        .ok()
        .unwrap();
    assert_eq!(opts.encoder_noise_deg, Some(vec![0.001, 0.002, 0.003]));
    for (bad, says) in [
        (
            json!([0.1, 0.2]),
            "2 values; give one for every joint or one per joint",
        ),
        (
            json!([-0.1]),
            "value 1 (-0.1) is not a standard deviation from 0 to 1 deg",
        ),
    ] {
        match checked(json!({ "encoder_noise_deg": bad })) {
            Err(WorkflowError::Field { field, message }) => {
                assert_eq!(field, "encoder_noise_deg");
                assert!(message.contains(says), "{message}");
            }
            other => panic!("{:?}", other.err()),
        }
    }
    let only = |o: &str| match checked(json!({ "only": [o] })) {
        Err(WorkflowError::Field { message, .. }) => message,
        other => panic!("{:?}", other.err()),
    };
    assert!(only("transmission_phi1:2").contains("give effect names without orders"));
    assert!(only("joint_gravity").contains("is not for the hybrid model"));
    // Each name once, and only those of this model.
    let m = only("gravty");
    assert_eq!(m.matches("transmission_phi1").count(), 1, "{m}");
    assert!(
        !m.contains("parallelogram") && !m.contains("joint_gravity"),
        "{m}"
    );
    let id = IdentifyRequest::from_json(json!({"model": "ur5", "effects": ["payload"]})).unwrap();
    match id.check() {
        Err(WorkflowError::Field { field, message }) => {
            assert_eq!(field, "effects");
            assert!(
                message.contains("'payload' is not for the ur5 model"),
                "{message}"
            );
        }
        other => panic!("{:?}", other.err()),
    }
}

#[test]
fn lists_labels_and_norms_take_the_forms_people_type() {
    let a: IdentifyRequest =
        IdentifyRequest::from_json(json!({"arm": 2, "fix": "dl1, dxaxis", "residual": "max"}))
            .unwrap();
    let b: IdentifyRequest = IdentifyRequest::from_json(
        json!({"arm": "2", "fix": ["dl1", "dxaxis"], "residual": "linf"}),
    )
    .unwrap();
    assert_eq!(a, b);
    assert_eq!(a.arm.as_deref(), Some("2"));
    assert_eq!(a.fix, ["dl1", "dxaxis"]);
    assert_eq!(a.residual, Residual::Linf);
    // `only` absent is the whole library; given, the names listed.
    let d = DiagnoseRequest::from_json(json!({"only": "drift,backlash_phi1"})).unwrap();
    assert_eq!(
        d.only,
        Some(vec!["drift".to_string(), "backlash_phi1".to_string()])
    );
    assert_eq!(DiagnoseRequest::default().only, None);
    // The encoder noise: one number, a list, or the command line's comma form.
    let noise = |v: Value| DiagnoseRequest::from_json(json!({ "encoder_noise_deg": v }));
    assert_eq!(noise(json!(0)).unwrap().encoder_noise_deg, Some(vec![0.0]));
    assert_eq!(
        noise(json!("0.003, 0.002,0.002"))
            .unwrap()
            .encoder_noise_deg,
        Some(vec![0.003, 0.002, 0.002])
    );
    assert_eq!(
        noise(json!([0.003, 0.002])).unwrap().encoder_noise_deg,
        Some(vec![0.003, 0.002])
    );
    assert_eq!(noise(json!(null)).unwrap().encoder_noise_deg, None);
    let (f, m) = field_error::<IdentifyRequest>(json!({"encoder_noise_deg": "a lot"}));
    assert_eq!(f, "encoder_noise_deg");
    assert!(m.contains("a number or a list of numbers"), "{m}");
}

#[test]
fn checks_against_the_model_name_the_field() {
    let check = |v: Value| match IdentifyRequest::from_json(v).unwrap().check() {
        Err(WorkflowError::Field { field, message }) => format!("{field}: {message}"),
        Err(e) => panic!("not a field error: {e}"),
        Ok(_) => "ok".into(),
    };
    assert!(check(json!({"fix": "dl1,nope"})).starts_with("fix: "));
    assert!(check(json!({"fix": "dl1,nope"})).contains("nope"));
    assert!(check(json!({"model": "abb99"})).contains("unknown model 'abb99'"));
    assert!(check(json!({"level": 4})).starts_with("level: 4"));
    assert!(check(json!({"model": "ur5", "level": 3})).starts_with("level: 3"));
    assert!(check(json!({"effects": ["transmission_phi4:x"]})).starts_with("effects: "));
    assert!(check(json!({"effects": ["backlash_q9"]})).starts_with("effects: "));
    assert_eq!(check(json!({"effects": ["transmission_phi4:3+5"]})), "ok");
    let robot =
        serde_json::to_value(kinematics::mdh::builtin("ur5").unwrap().description()).unwrap();
    assert!(check(json!({"model": "wam", "robot": robot})).starts_with("model: "));
    assert_eq!(check(json!({"model": "ur5", "robot": robot})), "ok");
    let diag = |v: Value| DiagnoseRequest::from_json(v).unwrap().check().err();
    assert!(
        matches!(diag(json!({"folds": 1})), Some(WorkflowError::Field { field, .. }) if field == "folds")
    );
    assert!(
        matches!(diag(json!({"cmm_noise_mm": 0.0})), Some(WorkflowError::Field { field, .. }) if field == "cmm_noise_mm")
    );
    assert!(
        matches!(diag(json!({"only": []})), Some(WorkflowError::Field { field, .. }) if field == "only")
    );
    assert!(diag(json!({})).is_none());
}

fn campaign(seed: u64) -> kinematics::campaign::Campaign {
    let model = kinematics::model_by_name("hybrid").unwrap();
    let truth = thesis_arm1("hybrid", model.parameters()).unwrap();
    let poses = boundary_poses_deg(15).iter().map(|q| q.to_vec()).collect();
    let spec = SimulationSpec::paragrip(poses, seed);
    simulate(model.as_ref(), &truth.si(), &spec).unwrap()
}

#[test]
fn the_identify_request_gives_the_report_of_the_steps_it_stands_for() {
    let c = campaign(4);
    let req = IdentifyRequest::from_json(json!({"model": "hybrid", "seed": 2})).unwrap();
    let zero = || 0.0;
    let from_request = identify(&req, &c, &zero).unwrap();
    let model = kinematics::model_by_name("hybrid").unwrap();
    let start = kinematics::ParameterSet::nominal(model.parameters());
    let by_steps = identify_campaign(
        model.as_ref(),
        &start,
        &c,
        None,
        &IdentifyOptions {
            seed: 2,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(from_request, by_steps);
    // The effects and the level reach the report without patching by the caller.
    let req = IdentifyRequest::from_json(json!({"effects": "backlash_phi1", "level": 3})).unwrap();
    let r = identify(&req, &c, &zero).unwrap();
    assert_eq!(r.level, 3);
    assert_eq!(r.effects.len(), 1);
    assert_eq!(r.effects[0].name, "backlash_phi1");
    assert!(r
        .parameters
        .iter()
        .any(|p| p.name.starts_with("backlash_phi1")));
    // A campaign problem is the campaign's, not a field's.
    let req = IdentifyRequest::from_json(json!({"arm": "9"})).unwrap();
    assert!(matches!(
        identify(&req, &c, &zero),
        Err(WorkflowError::Campaign(m)) if m.contains("no arm '9'")
    ));
}

/// A campaign's measured orientation (`rx_deg`..`rz_deg`) is read but every fit here uses
/// positions: identify, diagnose and evaluate say so instead of leaving a 6D campaign to
/// look calibrated in 6D, and say nothing when the campaign has none.
#[test]
fn a_measured_orientation_is_said_to_be_unused() {
    let m = kinematics::mdh::builtin("ur5").unwrap();
    let poses: Vec<Vec<f64>> = (0..40)
        .map(|i| {
            let t = i as f64;
            vec![
                (t * 37.0) % 300.0 - 150.0,
                -90.0 + (t * 23.0) % 120.0 - 60.0,
                (t * 53.0) % 240.0 - 120.0,
                (t * 71.0) % 300.0 - 150.0,
                (t * 29.0) % 300.0 - 150.0,
                (t * 41.0) % 300.0 - 150.0,
            ]
        })
        .collect();
    let spec = SimulationSpec {
        identification_poses_deg: poses,
        reference_poses_deg: vec![],
        encoder_noise_deg: vec![0.0; 6],
        ..SimulationSpec::paragrip(vec![], 3)
    };
    let plain = simulate(
        &m,
        &kinematics::ParameterSet::nominal(m.parameters()).si(),
        &spec,
    )
    .unwrap();
    let mut oriented = plain.clone();
    for r in oriented.rows.iter_mut().take(7) {
        r.orientation_deg = Some([180.0, 0.0, 90.0]);
    }
    let said = |w: &[String]| {
        w.iter()
            .any(|w| w.contains("orientation measured in 7 row(s)"))
    };
    let zero = || 0.0;
    let id = IdentifyRequest::from_json(json!({"model": "ur5"})).unwrap();
    assert!(said(&identify(&id, &oriented, &zero).unwrap().warnings));
    assert!(!identify(&id, &plain, &zero)
        .unwrap()
        .warnings
        .iter()
        .any(|w| w.contains("orientation")));
    let dg = DiagnoseRequest::from_json(json!({"model": "ur5", "only": ["scale_q2"]})).unwrap();
    let r = kinematics::workflow::diagnose(
        &dg,
        &oriented,
        None,
        &kinematics::runner::Sequential,
        &zero,
    )
    .unwrap();
    assert!(said(&r.warnings), "{:?}", r.warnings);
    let calibration = r.calibration_file(&m);
    let ev = EvaluateRequest::default();
    let e = kinematics::workflow::evaluate(&calibration, &oriented, &ev).unwrap();
    assert!(said(&e.warnings), "{:?}", e.warnings);
}
