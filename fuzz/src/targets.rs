//! The fuzz targets: every reader of user input, called as the CLI and the server call it.
//!
//! Each target takes the input's text (bytes that are not UTF-8 are replaced, as the readers
//! only ever see text: the server answers 400 to the rest) and returns the *outcome*: `ok`
//! with a little of what was read, or the first error with its digits blanked. The engine
//! keeps an input in its corpus when it gives an outcome not seen before, a cheap stand-in
//! for coverage on stable Rust (no sanitizer coverage without nightly).

use serde_json::{Map, Value};

use kinematics::Model;

pub struct Target {
    pub name: &'static str,
    /// What it reads, for `paracal-fuzz list`.
    pub reads: &'static str,
    /// JSON input: the engine also mutates it as a JSON tree.
    pub json: bool,
    pub run: fn(&str) -> String,
    /// Words the mutator inserts (column names, field names).
    pub dictionary: &'static [&'static str],
}

/// An error message as an outcome class: digits and the text in quotes blanked, cut to 60
/// characters, so "line 17" and "line 18" are the same outcome.
pub fn class(message: &str) -> String {
    let mut out = String::new();
    let mut quoted = false;
    for ch in message.chars() {
        match ch {
            '\'' | '"' | '`' => {
                quoted = !quoted;
                out.push('\'');
            }
            _ if quoted => {}
            c if c.is_ascii_digit() => {
                if !out.ends_with('#') {
                    out.push('#');
                }
            }
            c => out.push(c),
        }
        if out.len() >= 60 {
            break;
        }
    }
    out
}

fn first_csv_error(errors: &[kinematics::campaign::CsvError]) -> String {
    match errors.first() {
        Some(e) => format!(
            "err {} [{}]: {}",
            errors.len().min(3),
            e.column.as_deref().unwrap_or("-"),
            class(&e.message)
        ),
        None => "err with no message".into(),
    }
}

fn campaign_csv(text: &str) -> String {
    match kinematics::campaign::parse_campaign(text) {
        Ok(c) => format!("ok {} arms", c.arms().len().min(4)),
        Err(e) => first_csv_error(&e),
    }
}

fn selfcal_table(text: &str) -> String {
    match kinematics::campaign::parse_selfcal(text) {
        Ok(r) => format!("ok {}", r.len().min(3)),
        Err(e) => first_csv_error(&e),
    }
}

fn led_paths(text: &str) -> String {
    match kinematics::measure::sphere::parse_led_paths(text) {
        Ok(r) => format!("ok {}", r.len().min(3)),
        Err(e) => first_csv_error(&e),
    }
}

fn marks(text: &str) -> String {
    match kinematics::measure::register::parse_marks(text) {
        Ok(r) => format!("ok {}", r.len().min(3)),
        Err(e) => first_csv_error(&e),
    }
}

fn bursts(text: &str) -> String {
    match kinematics::measure::reduce::parse_bursts(text) {
        Ok(_) => "ok".into(),
        Err(e) => first_csv_error(&e),
    }
}

fn drift(text: &str) -> String {
    match kinematics::measure::drift::parse_drift(text) {
        Ok(r) => format!("ok {}", r.len().min(3)),
        Err(e) => first_csv_error(&e),
    }
}

fn jacobi(text: &str) -> String {
    let Ok(model) = kinematics::import::robot_for("jacobi", Some("ur5")) else {
        return "no ur5".into();
    };
    // Both sign conventions, as `--dif-sign` offers them.
    let sign = if text.len().is_multiple_of(2) {
        kinematics::import::DifSign::TargetMinusMeasured
    } else {
        kinematics::import::DifSign::MeasuredMinusTarget
    };
    match kinematics::import::jacobi(text, &model, sign) {
        Ok(_) => "ok".into(),
        Err(e) => first_csv_error(&e),
    }
}

fn landgraf(text: &str) -> String {
    let Ok(model) = kinematics::import::robot_for("landgraf", None) else {
        return "no ur10".into();
    };
    match kinematics::import::landgraf(text, &model) {
        Ok(_) => "ok".into(),
        Err(e) => first_csv_error(&e),
    }
}

fn structure_json(text: &str) -> String {
    match kinematics::stiffness::spec::parse_structure(text) {
        // A structure that reads is also solved unloaded, as `stiffness solve` would: the
        // assembly and factorisation see the fuzzed stiffnesses.
        Ok(s) if s.members.len() <= 40 => {
            match s.solve(&[], &kinematics::stiffness::SolveOptions::default()) {
                Ok(_) => "ok solved".into(),
                Err(e) => format!("ok, solve err: {}", class(&e.to_string())),
            }
        }
        Ok(_) => "ok large".into(),
        Err(e) => format!("err: {}", class(&e.to_string())),
    }
}

fn robot_file(text: &str) -> String {
    // A leading '{' is JSON, anything else TOML, as the file's extension decides in the CLI.
    let format = if text.trim_start().starts_with('{') {
        paracal::robots::RobotFormat::Json
    } else {
        paracal::robots::RobotFormat::Toml
    };
    let desc = match paracal::robots::parse_robot(text, format) {
        Ok(d) => d,
        Err(e) => return format!("err: {}", class(&e.message)),
    };
    match kinematics::mdh::MdhModel::new(desc) {
        Ok(model) => {
            let p = kinematics::params::ParameterSet::nominal(model.parameters()).si();
            let n = model.joint_names().len();
            let obs = kinematics::model::Observation::from_joints(vec![0.1; n]);
            let x = model.position(&p, &obs);
            format!(
                "ok {} joints, finite {}",
                n.min(8),
                x.iter().all(|v| v.is_finite())
            )
        }
        Err(e) => format!("model err: {}", class(&e.to_string())),
    }
}

fn job_params(text: &str) -> String {
    let v: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(_) => return "not json".into(),
    };
    let Some(name) = v.get("kind").and_then(Value::as_str) else {
        return "no kind".into();
    };
    let Some(kind) = paracal::http::registry::kind(name) else {
        return "unknown kind".into();
    };
    let params: Map<String, Value> = match v.get("params") {
        Some(Value::Object(m)) => m.clone(),
        _ => Map::new(),
    };
    match kind.prepare(params, &campaign_info()) {
        Ok(_) => format!("ok {name}"),
        Err(e) => format!("err {name}: {}", class(&e)),
    }
}

/// A campaign as the server describes it to `prepare`: a PARAGRIP arm, a UR5 and raw files
/// of every kind.
fn campaign_info() -> paracal::http::kinds::CampaignInfo {
    use paracal::http::kinds::{ArmSummary, CampaignInfo};
    CampaignInfo {
        id: 1,
        name: "fuzz".into(),
        arms: vec![
            ArmSummary {
                label: "1".into(),
                layout: "paragrip".into(),
                model: None,
                identification_rows: 15,
            },
            ArmSummary {
                label: "ur".into(),
                layout: "serial:6".into(),
                model: Some("ur5".into()),
                identification_rows: 40,
            },
        ],
        sets: vec![1, 2],
        raw_files: vec![
            (1, "leds".into()),
            (2, "marks".into()),
            (3, "raw".into()),
            (4, "reference".into()),
            (5, "frame".into()),
        ],
    }
}

fn calibration_json(text: &str) -> String {
    let file: kinematics::report::CalibrationFile = match serde_json::from_str(text) {
        Ok(f) => f,
        Err(e) => return format!("not a calibration: {:?}", e.classify()),
    };
    let model = match kinematics::workflow::model_from_calibration(&file) {
        Ok(m) => m,
        Err(e) => return format!("model err: {}", class(&e)),
    };
    match kinematics::report::parameters_from_file(model.parameters(), &file.parameters) {
        Ok(set) => {
            let n = model.joint_names().len();
            let obs = kinematics::model::Observation::from_joints(vec![0.2; n]);
            let x = model.position(&set.si(), &obs);
            format!("ok finite {}", x.iter().all(|v| v.is_finite()))
        }
        Err(e) => format!("params err: {}", class(&e)),
    }
}

fn verification_measured(text: &str) -> String {
    match kinematics::stiffness::verification::parse_measured(text) {
        Ok(m) => format!("ok {}", m.len().min(3)),
        Err(e) => first_csv_error(&e),
    }
}

fn nominal_frame(text: &str) -> String {
    match paracal::http::raw_files::parse_frame(text) {
        Ok(f) => format!("ok {}", f.marks.len().min(3)),
        Err(e) => format!("err: {}", class(&e.message)),
    }
}

fn selfcal_system(text: &str) -> String {
    match kinematics::selfcal::system::System::from_json(text) {
        Ok(_) => "ok".into(),
        Err(e) => format!("err: {}", class(&e.to_string())),
    }
}

const CSV_WORDS: &[&str] = &[
    "arm",
    "pose",
    "cycle",
    "role",
    "identification",
    "reference",
    "phi0_deg",
    "phi1_deg",
    "phi4_deg",
    "q1_deg",
    "q6_deg",
    "q7_deg",
    "x_mm",
    "y_mm",
    "z_mm",
    "rx_deg",
    "t_s",
    "payload_kg",
    "temp_c",
    "dir_phi1",
    "dir_q2",
    "setup",
    "sx_mm",
    "sz_mm",
    "led",
    "mark",
    "sample",
    "x_std_mm",
    "object_pose",
    "burst",
    "case",
    "dx_mm",
    "dy_mm",
    "dz_mm",
];
const JSON_WORDS: &[&str] = &[
    "\"name\"",
    "\"joints\"",
    "\"nodes\"",
    "\"members\"",
    "\"supports\"",
    "\"kind\"",
    "\"params\"",
    "\"model\"",
    "\"parameters\"",
    "\"value\"",
    "\"unit\"",
    "\"free\"",
    "\"effects\"",
    "\"robot\"",
    "\"arms\"",
    "\"marks\"",
    "\"mark\"",
    "\"position_mm\"",
    "\"level\"",
    "\"d_mm\"",
    "\"theta_deg\"",
    "\"alpha_deg\"",
    "\"a_mm\"",
    "\"mm\"",
    "\"deg\"",
    "\"hybrid\"",
    "\"serial\"",
    "\"ur5\"",
];

pub const TARGETS: &[Target] = &[
    Target {
        name: "campaign_csv",
        reads: "campaign CSV (kinematics::campaign::parse_campaign)",
        json: false,
        run: campaign_csv,
        dictionary: CSV_WORDS,
    },
    Target {
        name: "selfcal_table",
        reads: "self-calibration table (campaign::parse_selfcal)",
        json: false,
        run: selfcal_table,
        dictionary: CSV_WORDS,
    },
    Target {
        name: "led_paths",
        reads: "LED paths for the sphere fit (measure::sphere)",
        json: false,
        run: led_paths,
        dictionary: CSV_WORDS,
    },
    Target {
        name: "marks",
        reads: "registration marks (measure::register)",
        json: false,
        run: marks,
        dictionary: CSV_WORDS,
    },
    Target {
        name: "bursts",
        reads: "raw bursts (measure::reduce)",
        json: false,
        run: bursts,
        dictionary: CSV_WORDS,
    },
    Target {
        name: "drift",
        reads: "drift samples (measure::drift)",
        json: false,
        run: drift,
        dictionary: CSV_WORDS,
    },
    Target {
        name: "jacobi",
        reads: "Jacobi grid.csv importer (import::jacobi, UR5)",
        json: false,
        run: jacobi,
        dictionary: CSV_WORDS,
    },
    Target {
        name: "landgraf",
        reads: "Landgraf UR10 importer (import::landgraf)",
        json: false,
        run: landgraf,
        dictionary: CSV_WORDS,
    },
    Target {
        name: "structure_json",
        reads: "stiffness structure JSON, then an unloaded solve",
        json: true,
        run: structure_json,
        dictionary: JSON_WORDS,
    },
    Target {
        name: "robot_file",
        reads: "robot description, JSON or TOML (robots::parse_robot, MdhModel)",
        json: false,
        run: robot_file,
        dictionary: JSON_WORDS,
    },
    Target {
        name: "job_params",
        reads: "job parameters of every kind (http::kinds prepare)",
        json: true,
        run: job_params,
        dictionary: JSON_WORDS,
    },
    Target {
        name: "calibration_json",
        reads: "calibration file (report::CalibrationFile, model_from_calibration)",
        json: true,
        run: calibration_json,
        dictionary: JSON_WORDS,
    },
    Target {
        name: "verification_measured",
        reads: "a lab's measurements of the Table 9-7 cases (stiffness::verification)",
        json: false,
        run: verification_measured,
        dictionary: CSV_WORDS,
    },
    Target {
        name: "nominal_frame",
        reads: "nominal frame of the registration marks (http::raw_files)",
        json: true,
        run: nominal_frame,
        dictionary: JSON_WORDS,
    },
    Target {
        name: "selfcal_system",
        reads: "handling-system JSON (selfcal::system::System)",
        json: true,
        run: selfcal_system,
        dictionary: JSON_WORDS,
    },
];

#[cfg(test)]
mod tests {
    use super::class;

    #[test]
    fn classes_blank_numbers_and_quoted_text() {
        assert_eq!(
            class("line 17: 'abc' is not a number"),
            "line #: '' is not a number"
        );
        assert_eq!(
            class("line 18: 'xyz' is not a number"),
            "line #: '' is not a number"
        );
    }
}
