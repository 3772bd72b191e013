//! `paracal simulate`: a synthetic campaign for a chosen truth.

use std::path::PathBuf;

use clap::Args;

use kinematics::campaign::write_campaign;
use kinematics::paragrip::{boundary_poses_deg, Workspace};
use kinematics::report::{parameter_reports, parameters_from_file, CalibrationFile};
use kinematics::simulate::{
    random_truth, simulate, thesis_arm1, SimulationSpec, ENCODER_NOISE_DEG,
};
use kinematics::ParameterSet;

use super::{read_text, to_json, write_output, CliError};

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Model of the truth: serial or hybrid.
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
    /// Also write the truth as a calibration JSON file.
    #[arg(long)]
    pub truth_out: Option<PathBuf>,
}

pub fn run(a: SimulateArgs) -> Result<(), CliError> {
    let model = kinematics::model_by_name(&a.model).ok_or_else(|| {
        CliError::input(format!(
            "unknown model '{}'; known models: {}",
            a.model,
            kinematics::MODEL_NAMES.join(", ")
        ))
    })?;
    let specs = model.parameters();
    let truth: ParameterSet = match a.truth.as_str() {
        "thesis" => thesis_arm1(model.name(), specs)
            .ok_or_else(|| CliError::input("no thesis truth for this model"))?,
        "random" => random_truth(specs, a.seed.wrapping_add(1000)),
        "nominal" => ParameterSet::nominal(specs),
        path => {
            let text = read_text(std::path::Path::new(path))?;
            let file: CalibrationFile = serde_json::from_str(&text).map_err(|e| {
                CliError::input(format!("--truth {path}: not a calibration file: {e}"))
            })?;
            if file.model != model.name() {
                return Err(CliError::input(format!(
                    "--truth {path}: a {} calibration, but --model is {}",
                    file.model,
                    model.name()
                )));
            }
            parameters_from_file(specs, &file.parameters)
                .map_err(|e| CliError::input(format!("--truth {path}: {e}")))?
        }
    };
    let default_count = if model.name() == "serial" { 12 } else { 15 };
    let poses: Vec<Vec<f64>> = if a.poses == "boundary" {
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
    };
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
    let mut spec = SimulationSpec::paragrip(poses, a.seed);
    spec.arm = a.arm.clone();
    spec.identification_cycles = a.identification_cycles.max(1);
    spec.reference_cycles = a.reference_cycles;
    if a.reference_cycles == 0 {
        spec.reference_poses_deg.clear();
    }
    spec.cmm_noise_mm = [a.noise_mm; 3];
    spec.encoder_noise_deg = encoder;
    spec.repeatability_deg = a.repeatability_deg;
    let campaign = simulate(model.as_ref(), &truth.si(), &spec).map_err(CliError::input)?;
    let csv = write_campaign(&campaign);
    if let Some(path) = &a.truth_out {
        let file = CalibrationFile {
            model: model.name().to_string(),
            level: None,
            parameters: parameter_reports(&truth, None),
        };
        write_output(path, &to_json(&file))?;
    }
    match &a.out {
        Some(path) => write_output(path, &csv)?,
        None => print!("{csv}"),
    }
    Ok(())
}
