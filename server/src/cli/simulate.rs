//! `paracal simulate`: a synthetic campaign for a chosen truth.

use std::path::PathBuf;

use clap::Args;

use kinematics::campaign::write_campaign;
use kinematics::effects::{Augmented, Effect};
use kinematics::paragrip::{boundary_poses_deg, Workspace};
use kinematics::report::{parameter_reports, parameters_from_file, CalibrationFile};
use kinematics::simulate::{
    random_truth, simulate, thesis_arm1, SimulationSpec, ENCODER_NOISE_DEG,
};
use kinematics::ParameterSet;

use super::{read_text, to_json, write_output, CliError};

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Model of the truth: serial or hybrid (the simulator draws PARAGRIP workspace poses).
    #[arg(long, default_value = "hybrid")]
    pub model: String,
    /// The truth: `thesis` (arm 1 of thesis Annex 9.3), `random` (typical magnitudes),
    /// `nominal`, or a calibration JSON file.
    #[arg(long, default_value = "thesis")]
    pub truth: String,
    /// Identification poses: `boundary` (15 for hybrid, 12 for serial), or a number of random
    /// poses in the workspace.
    #[arg(long, default_value = "boundary")]
    pub poses: String,
    /// Cycles of each identification pose.
    #[arg(long, default_value_t = 1)]
    pub identification_cycles: u32,
    /// Cycles of each of the five ISO 9283 reference poses (Table 4-4); 0 for none.
    #[arg(long, default_value_t = 30)]
    pub reference_cycles: u32,
    /// CMM noise, standard deviation per axis in mm.
    #[arg(long, default_value_t = 0.02)]
    pub noise_mm: f64,
    /// Encoder noise per joint in degrees, comma separated (default thesis Table 6-1).
    #[arg(long)]
    pub encoder_noise_deg: Option<String>,
    /// Scatter of the actual joint positions between cycles, deg.
    #[arg(long, default_value_t = 0.001)]
    pub repeatability_deg: f64,
    #[arg(long, default_value = "1")]
    pub arm: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the campaign CSV here instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Effects in the truth, comma separated (as `identify --effects`), e.g.
    /// `backlash_phi1,transmission_phi4:3`.
    #[arg(long, value_name = "EFFECTS")]
    pub effects: Option<String>,
    /// Truth parameter values, `name=value` comma separated (deg, mm, ...), e.g.
    /// `backlash_phi1.b=0.03,dl2=-0.5`.
    #[arg(long, value_name = "VALUES")]
    pub set: Option<String>,
    /// Record a random approach direction per joint and pose (dir_* columns).
    #[arg(long)]
    pub directions: bool,
    /// Payloads in kg cycled over the poses (payload_kg column), comma separated.
    #[arg(long, value_name = "KG")]
    pub payloads_kg: Option<String>,
    /// Temperature column: START:RATE (deg C and K per hour), e.g. 20:2.
    #[arg(long, value_name = "START:RATE")]
    pub temperature_c: Option<String>,
    /// Seconds between two measurements (t_s column).
    #[arg(long, default_value_t = 20.0)]
    pub seconds_per_measurement: f64,
    /// Also write the truth as a calibration JSON file.
    #[arg(long)]
    pub truth_out: Option<PathBuf>,
    /// The truth sags under its own weight: the stiffness model's gravity sag is added to
    /// each pose (a level-3 truth, thesis eq. 4.51; also implied by a truth file of level 3).
    #[arg(long)]
    pub gravity: bool,
}

pub fn run(a: SimulateArgs) -> Result<(), CliError> {
    let model = super::load_model(&a.model, None)?;
    if model.joint_names() != kinematics::paragrip::JOINTS {
        return Err(CliError::input(format!(
            "--model {}: the simulator draws PARAGRIP workspace and reference poses; for a \
             serial robot import its measured campaign (`paracal import`) instead",
            model.name()
        )));
    }
    // The truth model: the base model, the effects of a truth file, or `--effects`.
    let file_truth = truth_file(&a, model.as_ref())?;
    let mut effect_specs = file_truth
        .as_ref()
        .map(|f| f.effect_list())
        .unwrap_or_default();
    if let Some(list) = &a.effects {
        effect_specs.extend(
            kinematics::workflow::request::parse_effect_list(
                &kinematics::workflow::request::split_list(list),
            )
            .map_err(|e| CliError::input(format!("--{e}")))?,
        );
    }
    let joints = model.joint_names();
    let truth_model: Box<dyn kinematics::Model> = if effect_specs.is_empty() {
        super::load_model(&a.model, None)?
    } else {
        let effects = effect_specs
            .iter()
            .map(|e| {
                Effect::from_spec(e, &joints)
                    .map_err(|m| CliError::input(format!("--effects: {m}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Box::new(
            Augmented::new_on(model.as_ref(), effects)
                .map_err(|m| CliError::input(format!("--effects: {m}")))?,
        )
    };
    let level = if a.gravity || file_truth.as_ref().and_then(|f| f.level) == Some(3) {
        3
    } else {
        2
    };
    let truth_model = kinematics::workflow::model_at_level(truth_model, level)
        .map_err(|e| CliError::input(format!("--gravity: {e}")))?;
    let truth = truth_values(
        &a,
        model.as_ref(),
        truth_model.as_ref(),
        file_truth.as_ref(),
    )?;
    let spec = simulation_spec(&a, poses(&a, model.as_ref())?)?;
    let campaign = simulate(truth_model.as_ref(), &truth.si(), &spec).map_err(CliError::input)?;
    let csv = write_campaign(&campaign);
    if let Some(path) = &a.truth_out {
        let file = CalibrationFile {
            model: model.name().to_string(),
            level: (level == 3).then_some(3),
            effects: effect_specs
                .iter()
                .cloned()
                .map(kinematics::report::EffectEntry::Spec)
                .collect(),
            effect_specs: vec![],
            parameters: parameter_reports(&truth, None),
            robot: kinematics::report::custom_robot(model.as_ref()),
        };
        write_output(path, to_json(&file))?;
    }
    match &a.out {
        Some(path) => write_output(path, &csv)?,
        None => out!("{csv}"),
    }
    Ok(())
}

/// The calibration file `--truth` names (None for `thesis`, `random`, `nominal`), checked to
/// be of `model`.
fn truth_file(
    a: &SimulateArgs,
    model: &dyn kinematics::Model,
) -> Result<Option<CalibrationFile>, CliError> {
    let mut file_truth: Option<CalibrationFile> = None;
    if !matches!(a.truth.as_str(), "thesis" | "random" | "nominal") {
        let path = a.truth.as_str();
        let text = read_text(std::path::Path::new(path))?;
        let file: CalibrationFile = serde_json::from_str(&text)
            .map_err(|e| CliError::input(format!("--truth {path}: not a calibration file: {e}")))?;
        if file.model != model.name() {
            return Err(CliError::input(format!(
                "--truth {path}: a {} calibration, but --model is {}",
                file.model,
                model.name()
            )));
        }
        file_truth = Some(file);
    }
    Ok(file_truth)
}

/// The true parameter values: the `--truth` geometry on the truth model's parameters, then
/// `--set`.
fn truth_values(
    a: &SimulateArgs,
    model: &dyn kinematics::Model,
    truth_model: &dyn kinematics::Model,
    file_truth: Option<&CalibrationFile>,
) -> Result<ParameterSet, CliError> {
    let specs = truth_model.parameters();
    let geometry: ParameterSet = match (a.truth.as_str(), file_truth) {
        ("thesis", _) => thesis_arm1(model.name(), model.parameters())
            .ok_or_else(|| CliError::input("no thesis truth for this model"))?,
        ("random", _) => random_truth(model.parameters(), a.seed.wrapping_add(1000)),
        (_, Some(file)) => parameters_from_file(specs, &file.parameters)
            .map_err(|e| CliError::input(format!("--truth {}: {e}", a.truth)))?,
        _ => ParameterSet::nominal(model.parameters()),
    };
    let mut truth = ParameterSet::nominal(specs);
    for (i, sp) in geometry.specs.iter().enumerate() {
        truth
            .set(&sp.name, geometry.values[i])
            .map_err(|e| CliError::input(e.to_string()))?;
    }
    if let Some(list) = &a.set {
        for item in list.split(',').map(str::trim).filter(|x| !x.is_empty()) {
            let (n, v) = item
                .split_once('=')
                .ok_or_else(|| CliError::input(format!("--set: '{item}' is not name=value")))?;
            let v: f64 = v
                .trim()
                .parse()
                .map_err(|_| CliError::input(format!("--set {item}: '{v}' is not a number")))?;
            truth
                .set(n.trim(), v)
                .map_err(|e| CliError::input(format!("--set: {e}")))?;
        }
    }
    Ok(truth)
}

/// The identification poses of `--poses`: the boundary set, or N random workspace poses.
fn poses(a: &SimulateArgs, model: &dyn kinematics::Model) -> Result<Vec<Vec<f64>>, CliError> {
    let default_count = if model.name() == "serial" { 12 } else { 15 };
    Ok(if a.poses == "boundary" {
        boundary_poses_deg(default_count)
            .into_iter()
            .map(|q| q.to_vec())
            .collect()
    } else {
        let n: usize = a.poses.parse().map_err(|_| {
            CliError::input(format!(
                "--poses: '{}' is neither 'boundary' nor a number",
                a.poses
            ))
        })?;
        if n == 0 || n > 1_000_000 {
            return Err(CliError::input("--poses: between 1 and 1000000 poses"));
        }
        Workspace::default()
            .random_deg(n, a.seed.wrapping_mul(7919).wrapping_add(17))
            .into_iter()
            .map(|q| q.to_vec())
            .collect()
    })
}

/// The simulation settings of the options: cycles, noise, directions, payloads,
/// temperature, timing.
fn simulation_spec(a: &SimulateArgs, poses: Vec<Vec<f64>>) -> Result<SimulationSpec, CliError> {
    let encoder = match &a.encoder_noise_deg {
        None => ENCODER_NOISE_DEG.to_vec(),
        Some(list) => list
            .split(',')
            .map(|s| {
                s.trim().parse::<f64>().map_err(|_| {
                    CliError::input(format!("--encoder-noise-deg: '{s}' is not a number"))
                })
            })
            .collect::<Result<Vec<f64>, CliError>>()?,
    };
    if a.identification_cycles == 0 {
        return Err(CliError::input(
            "--identification-cycles: at least 1 (each pose is measured once or more)",
        ));
    }
    // The campaign is built in memory before it is written: bound its rows as --poses is
    // bound, at a million (a few hundred MB).
    let n_ref = if a.reference_cycles == 0 {
        0
    } else {
        SimulationSpec::paragrip(Vec::new(), 0)
            .reference_poses_deg
            .len()
    };
    let rows = poses.len() as u64 * a.identification_cycles as u64
        + n_ref as u64 * a.reference_cycles as u64;
    if rows > 1_000_000 {
        return Err(CliError::input(format!(
            "--identification-cycles, --reference-cycles: {rows} rows; at most 1000000"
        )));
    }
    let mut spec = SimulationSpec::paragrip(poses, a.seed);
    spec.arm = a.arm.clone();
    spec.identification_cycles = a.identification_cycles;
    spec.reference_cycles = a.reference_cycles;
    if a.reference_cycles == 0 {
        spec.reference_poses_deg.clear();
    }
    spec.cmm_noise_mm = [a.noise_mm; 3];
    spec.encoder_noise_deg = encoder;
    spec.repeatability_deg = a.repeatability_deg;
    spec.random_directions = a.directions;
    if let Some(list) = &a.payloads_kg {
        spec.payloads_kg = list
            .split(',')
            .map(|x| {
                x.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite() && *v >= 0.0)
                    .ok_or_else(|| {
                        CliError::input(format!("--payloads-kg: '{x}' is not a mass in kg"))
                    })
            })
            .collect::<Result<Vec<f64>, CliError>>()?;
    }
    if let Some(t) = &a.temperature_c {
        let (t0, rate) = t
            .split_once(':')
            .and_then(|(a, b)| Some((a.trim().parse::<f64>().ok()?, b.trim().parse::<f64>().ok()?)))
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .ok_or_else(|| CliError::input(format!("--temperature-c: '{t}' is not START:RATE")))?;
        spec.temperature_c = Some((t0, rate));
    }
    if !(a.seconds_per_measurement.is_finite() && a.seconds_per_measurement >= 0.0) {
        return Err(CliError::input(
            "--seconds-per-measurement must be a non-negative number",
        ));
    }
    spec.seconds_per_measurement = a.seconds_per_measurement;
    Ok(spec)
}
