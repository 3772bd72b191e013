//! Synthetic campaigns: a truth (a model and its parameter deviations), identification and
//! reference poses with cycles, CMM noise and encoder noise, written as the spec's campaign.
//!
//! The truth is any [`Model`], so a truth that sags under gravity or carries a transmission
//! error is a model extended by that effect; the generator does not need to know.

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use crate::campaign::{Campaign, JointLayout, Measurement, Role};
use crate::model::{Model, Observation};
use crate::params::{ParamSpec, ParameterSet};

/// Encoder noise of the arm's joints phi0, phi1, phi4 in degrees (thesis Table 6-1).
pub const ENCODER_NOISE_DEG: [f64; 3] = [0.003, 0.002, 0.002];

/// What to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationSpec {
    pub arm: String,
    /// Commanded identification poses, degrees.
    pub identification_poses_deg: Vec<Vec<f64>>,
    pub identification_cycles: u32,
    /// Commanded reference poses, degrees.
    pub reference_poses_deg: Vec<Vec<f64>>,
    /// EN ISO 9283 asks for 30 cycles.
    pub reference_cycles: u32,
    /// Standard deviation of the CMM per axis, mm.
    pub cmm_noise_mm: [f64; 3],
    /// Standard deviation of each encoder reading, degrees.
    pub encoder_noise_deg: Vec<f64>,
    /// Scatter of the actual joint positions between cycles (the arm's repeatability), deg.
    pub repeatability_deg: f64,
    /// Seconds between two measurements (the `t_s` column).
    pub seconds_per_measurement: f64,
    pub seed: u64,
    /// Record a random approach direction (+1/-1) per joint and pose (`dir_*` columns).
    pub random_directions: bool,
    /// Payloads (kg) cycled over the poses (`payload_kg` column); empty: no column.
    pub payloads_kg: Vec<f64>,
    /// Temperature (`temp_c` column): start value and rate per hour; `None`: no column.
    pub temperature_c: Option<(f64, f64)>,
}

impl SimulationSpec {
    /// A PARAGRIP arm campaign: the given identification poses, the five Table 4-4 reference
    /// poses with 30 cycles, CMM noise 0.02 mm, encoder noise of Table 6-1.
    pub fn paragrip(identification_poses_deg: Vec<Vec<f64>>, seed: u64) -> Self {
        SimulationSpec {
            arm: "1".into(),
            identification_poses_deg,
            identification_cycles: 1,
            reference_poses_deg: crate::paragrip::reference_poses_deg()
                .into_iter()
                .map(|q| q.to_vec())
                .collect(),
            reference_cycles: 30,
            cmm_noise_mm: [0.02; 3],
            encoder_noise_deg: ENCODER_NOISE_DEG.to_vec(),
            repeatability_deg: 0.001,
            seconds_per_measurement: 20.0,
            seed,
            random_directions: false,
            payloads_kg: vec![],
            temperature_c: None,
        }
    }
}

fn normal(sigma: f64) -> Normal<f64> {
    // sigma >= 0 is checked by the callers; Normal::new only fails for a negative or NaN one.
    Normal::new(0.0, sigma.max(0.0)).unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("zero"))
}

/// The settings a simulation can run with: one encoder noise per joint, noise levels that
/// keep the file within what a reader takes, an arm label.
fn check_spec(spec: &SimulationSpec, nj: usize) -> Result<(), String> {
    if spec.encoder_noise_deg.len() != nj {
        return Err(format!(
            "encoder noise has {} entries for {} joints",
            spec.encoder_noise_deg.len(),
            nj
        ));
    }
    if spec
        .cmm_noise_mm
        .iter()
        .any(|s| !(s.is_finite() && *s >= 0.0))
        || spec
            .encoder_noise_deg
            .iter()
            .any(|s| !(s.is_finite() && *s >= 0.0))
        || !(spec.repeatability_deg.is_finite() && spec.repeatability_deg >= 0.0)
    {
        return Err("noise levels must be finite and non-negative".into());
    }
    // Beyond these a campaign's positions or readings leave what DATA.md lets a file hold
    // (5 m, 360 deg), and the simulator would write a file its own reader refuses.
    if spec.cmm_noise_mm.iter().any(|s| *s > 100.0)
        || spec.encoder_noise_deg.iter().any(|s| *s > 10.0)
        || spec.repeatability_deg > 10.0
    {
        return Err(
            "noise levels: the CMM's at most 100 mm per axis, the encoders' and the \
             repeatability at most 10 deg"
                .into(),
        );
    }
    if spec.arm.trim().is_empty() {
        return Err("arm: the arm label is empty".into());
    }
    Ok(())
}

/// Simulates a campaign. The truth model gets the actual joint positions; the file records
/// noisy encoder readings of them and noisy CMM positions.
pub fn simulate(
    truth: &dyn Model,
    truth_params_si: &[f64],
    spec: &SimulationSpec,
) -> Result<Campaign, String> {
    let nj = truth.joint_names().len();
    check_spec(spec, nj)?;
    let mut rng = StdRng::seed_from_u64(spec.seed);
    let cmm: Vec<Normal<f64>> = spec.cmm_noise_mm.iter().map(|&s| normal(s)).collect();
    let enc: Vec<Normal<f64>> = spec.encoder_noise_deg.iter().map(|&s| normal(s)).collect();
    let rep = normal(spec.repeatability_deg);
    let layout = if crate::paragrip::is_paragrip(truth) {
        JointLayout::Paragrip
    } else {
        JointLayout::Serial { joints: nj }
    };
    let mut rows = Vec::new();
    let mut t = 0.0;
    let groups = [
        (
            Role::Identification,
            &spec.identification_poses_deg,
            spec.identification_cycles,
            "P",
        ),
        (
            Role::Reference,
            &spec.reference_poses_deg,
            spec.reference_cycles,
            "R",
        ),
    ];
    let mut pose_offset = 0;
    for (role, poses, cycles, prefix) in groups {
        let width = if prefix == "P" { 2 } else { 1 };
        for (k, q_cmd) in poses.iter().enumerate() {
            if q_cmd.len() != nj {
                return Err(format!(
                    "pose {} has {} joints, the model {}",
                    k + 1,
                    q_cmd.len(),
                    nj
                ));
            }
            let label = format!("{prefix}{:0width$}", k + 1);
            // Context of the pose: the approach direction and payload hold for all its
            // cycles (a pose is approached the same way each time).
            let dir: Vec<Option<i8>> = (0..nj)
                .map(|_| {
                    spec.random_directions
                        .then(|| if rng.random_bool(0.5) { 1 } else { -1 })
                })
                .collect();
            let payload = (!spec.payloads_kg.is_empty())
                .then(|| spec.payloads_kg[(k + pose_offset) % spec.payloads_kg.len()]);
            for cycle in 1..=cycles.max(1) {
                let actual: Vec<f64> = q_cmd.iter().map(|q| q + rep.sample(&mut rng)).collect();
                let mut obs =
                    Observation::from_joints(actual.iter().map(|d| d.to_radians()).collect());
                obs.t_s = Some(t);
                obs.dir = dir.clone();
                obs.payload_kg = payload;
                obs.temp_c = spec.temperature_c.map(|(t0, rate)| t0 + rate * t / 3600.0);
                let r = truth.position(truth_params_si, &obs);
                if !r.iter().all(|v| v.is_finite()) {
                    return Err(format!("the truth model has no solution at pose {label}"));
                }
                let reading: Vec<f64> = actual
                    .iter()
                    .zip(&enc)
                    .map(|(q, e)| q + e.sample(&mut rng))
                    .collect();
                let noisy = r * 1e3
                    + Vector3::new(
                        cmm[0].sample(&mut rng),
                        cmm[1].sample(&mut rng),
                        cmm[2].sample(&mut rng),
                    );
                rows.push(Measurement {
                    line: rows.len() + 2,
                    arm: spec.arm.clone(),
                    pose: label.clone(),
                    cycle,
                    role,
                    joints_deg: reading,
                    position_mm: [noisy.x, noisy.y, noisy.z],
                    orientation_deg: None,
                    t_s: Some(t),
                    payload_kg: obs.payload_kg,
                    dir: obs.dir.clone(),
                    temp_c: obs.temp_c,
                    setup: String::new(),
                    std_mm: [None; 3],
                    extra: vec![],
                });
                t += spec.seconds_per_measurement;
            }
        }
        pose_offset += poses.len();
    }
    let mut columns: Vec<String> = ["arm", "pose", "cycle", "role"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    columns.extend(truth.joint_names().iter().map(|j| format!("{j}_deg")));
    columns.extend(
        ["x_mm", "y_mm", "z_mm", "t_s"]
            .iter()
            .map(|s| s.to_string()),
    );
    if spec.random_directions {
        columns.extend(truth.joint_names().iter().map(|j| format!("dir_{j}")));
    }
    if !spec.payloads_kg.is_empty() {
        columns.push("payload_kg".into());
    }
    if spec.temperature_c.is_some() {
        columns.push("temp_c".into());
    }
    Ok(Campaign {
        layout,
        columns,
        extra_columns: vec![],
        rows,
    })
}

/// A random truth: every parameter that is free by default drawn from N(0, typical^2).
pub fn random_truth(specs: &[ParamSpec], seed: u64) -> ParameterSet {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut set = ParameterSet::nominal(specs);
    for (i, s) in specs.iter().enumerate() {
        if s.free_by_default {
            set.values[i] = normal(s.typical).sample(&mut rng);
        }
    }
    set
}

/// The parameters identified for arm 1 of the thesis: hybrid model, level 3 (Table 9-2) or
/// serial model, level 2 (Table 9-3). Deviations in deg and mm.
pub fn thesis_arm1(model_name: &str, specs: &[ParamSpec]) -> Option<ParameterSet> {
    let values: &[(&str, f64)] = match model_name {
        "hybrid" => &[
            ("dphi0", 0.106),
            ("dphi1", -0.475),
            ("dphi4", -0.424),
            ("dl1", 349.950 - 350.0),
            ("dl2", 149.873 - 150.0),
            ("dl3", 349.885 - 350.0),
            ("dlk", 629.087 - 629.3),
            ("dx", -0.766),
            ("dy", -0.945),
            ("dz", 1.120),
            ("dytcp", -0.369),
            ("dalpha", 0.139),
            ("dbeta", -0.224),
            ("dxaxis", -0.496),
        ],
        "serial" => &[
            ("dphi0", 0.059),
            ("dphi1", -0.165),
            ("dphi4", -0.223),
            ("dl1", 348.894 - 350.0),
            ("dlk", 630.200 - 629.3),
            ("dx", -1.615),
            ("dy", -0.752),
            ("dz", 1.083),
            ("dytcp", -0.248),
            ("dalpha", 0.154),
            ("dbeta", -0.126),
        ],
        _ => return None,
    };
    let mut set = ParameterSet::nominal(specs);
    for (name, v) in values {
        set.set(name, *v).ok()?;
    }
    Some(set)
}
