//! Monte Carlo verification of the self-calibration (thesis 6.6): random grasp points
//! (eq. 6.46, sigma 3 mm), wrist-joint offsets (eq. 6.47, sigma 0.48 deg), encoder noise
//! (eq. 6.48, 6.49, Table 6-1) and arm position errors per direction (eq. 6.50, Table 6-2);
//! each trial identifies and then evaluates the object accuracy at the reference poses with
//! the nominal arm models, the calibrated arms before and after self-calibration (6.6.3).
//!
//! Trials are independent and each has its own seeded generator (from the study seed and the
//! trial index), so a study gives the same numbers on any number of threads. The crate has no
//! threads: a caller passes a [`Runner`] (the server's runs on scoped threads).

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::accuracy::{mean_accuracy, normal3, reference_accuracy, std_normal, ObjectAccuracy};
use super::identify::{identify, PoseReading, Problem, SelfcalIdentifyOptions};
use super::object::{wrist_angles, Pose};
use super::system::System;
use super::SelfcalError;
use crate::runner::Runner;

/// Encoder noise of Table 6-1 (deg): phi0, phi1, phi4, alpha_R.
pub const ENCODER_SIGMA_DEG: [f64; 4] = [0.003, 0.002, 0.002, 0.02];
/// Grasp point tolerance, one standard deviation per surface coordinate (mm), 6.6.1.
pub const GRASP_SIGMA_MM: f64 = 3.0;
/// Wrist-joint offset, one standard deviation (deg), 6.6.1.
pub const WRIST_SIGMA_DEG: f64 = 0.48;

/// The true state of one simulated system.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    /// Surface coordinates of each arm's grasp point (mm).
    pub surface_mm: Vec<[f64; 2]>,
    /// Wrist-joint offsets dalpha_R (deg).
    pub wrist_offset_deg: Vec<f64>,
}

impl Truth {
    pub fn nominal(system: &System) -> Truth {
        Truth {
            surface_mm: system.nominal_uv(),
            wrist_offset_deg: vec![0.0; system.arms.len()],
        }
    }

    /// Eq. 6.46 and 6.47: normal deviations about the nominal values.
    pub fn draw<R: Rng>(
        system: &System,
        grasp_sigma_mm: f64,
        wrist_sigma_deg: f64,
        rng: &mut R,
    ) -> Truth {
        Truth {
            surface_mm: system
                .arms
                .iter()
                .map(|a| {
                    [
                        a.nominal_uv[0] + grasp_sigma_mm * std_normal(rng),
                        a.nominal_uv[1] + grasp_sigma_mm * std_normal(rng),
                    ]
                })
                .collect(),
            wrist_offset_deg: system
                .arms
                .iter()
                .map(|_| wrist_sigma_deg * std_normal(rng))
                .collect(),
        }
    }
}

/// The noise of simulated readings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Noise {
    /// Arm position error per direction of 0A_i (mm), eq. 6.50.
    pub arm_sigma_mm: [f64; 3],
    /// Encoder noise phi0, phi1, phi4, alpha_R (deg), eq. 6.48, 6.49.
    pub encoder_sigma_deg: [f64; 4],
}

/// Readings of the system holding the object at each of `poses` with the true grasp points:
/// the actual TCP of arm i is the grasp point; the calibrated model, whose error is a normal
/// vector of `arm_sigma_mm` per direction, maps the joints the arm really has to the actual
/// TCP plus that error; the encoders add their noise; the measured wrist angle is the actual
/// one (eq. 6.15 at the true object orientation) plus the offset (eq. 6.25) plus noise.
pub fn simulate_readings<R: Rng>(
    system: &System,
    truth: &Truth,
    poses: &[Pose],
    noise: &Noise,
    rng: &mut R,
) -> Result<Vec<PoseReading>, SelfcalError> {
    let enc = noise.encoder_sigma_deg.map(f64::to_radians);
    let mut out = Vec::with_capacity(poses.len());
    for (j, pose) in poses.iter().enumerate() {
        let mut joints = Vec::with_capacity(system.arms.len());
        let mut alpha_r = Vec::with_capacity(system.arms.len());
        for (k, arm) in system.arms.iter().enumerate() {
            let actual = pose.apply(&arm.grasp_point(truth.surface_mm[k]));
            let model_error: Vector3<f64> = arm.base_rot * normal3(rng, &noise.arm_sigma_mm);
            let q = arm
                .inverse(&arm.calibrated, &(actual + model_error))
                .ok_or_else(|| {
                    SelfcalError::Input(format!(
                        "pose {}: arm {} cannot reach its true grasp point",
                        j + 1,
                        arm.label
                    ))
                })?;
            let (ex, ey) = arm.wrist_axes(&arm.calibrated, &q);
            let (ar, _) =
                wrist_angles(&ex, &ey, &(pose.rot * arm.plane.normal)).ok_or_else(|| {
                    SelfcalError::Geometry(format!("pose {}: arm {} is singular", j + 1, arm.label))
                })?;
            let offset = truth.wrist_offset_deg[k].to_radians();
            alpha_r.push(ar + offset + enc[3] * std_normal(rng));
            joints.push([
                q[0] + enc[0] * std_normal(rng),
                q[1] + enc[1] * std_normal(rng),
                q[2] + enc[2] * std_normal(rng),
            ]);
        }
        out.push(PoseReading {
            pose: format!("O{:02}", j + 1),
            joints,
            alpha_r,
        });
    }
    Ok(out)
}

/// Settings of a study.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StudyOptions {
    pub trials: usize,
    pub seed: u64,
    pub grasp_sigma_mm: f64,
    pub wrist_sigma_deg: f64,
    pub encoder_sigma_deg: [f64; 4],
    /// Accuracy of the arm models used for the identification and for "before"/"after" (mm
    /// per direction); the system's calibrated accuracy by default.
    pub arm_sigma_mm: [f64; 3],
    /// Accuracy of the nominal arm models, for "nominal".
    pub nominal_arm_sigma_mm: [f64; 3],
    pub identify: SelfcalIdentifyOptions,
}

impl StudyOptions {
    pub fn thesis(system: &System, trials: usize, seed: u64) -> StudyOptions {
        StudyOptions {
            trials,
            seed,
            grasp_sigma_mm: GRASP_SIGMA_MM,
            wrist_sigma_deg: WRIST_SIGMA_DEG,
            encoder_sigma_deg: ENCODER_SIGMA_DEG,
            arm_sigma_mm: system.spec.accuracy.calibrated_mm,
            nominal_arm_sigma_mm: system.spec.accuracy.nominal_mm,
            identify: SelfcalIdentifyOptions::default(),
        }
    }
}

/// The outcome of one trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    pub nominal: ObjectAccuracy,
    pub before: ObjectAccuracy,
    /// None when the identification failed.
    pub after: Option<ObjectAccuracy>,
    /// Mean absolute deviation of the identified from the true surface coordinates (mm): the
    /// thesis' "mean grasp point deviation" (its input, 3 mm sigma, is 2.4 mm by this measure).
    pub grasp_deviation_mm: Option<f64>,
    /// Mean absolute deviation of the identified wrist-joint offsets (deg).
    pub wrist_deviation_deg: Option<f64>,
    pub r_sc: Option<f64>,
    pub error: Option<String>,
}

/// The generator of trial `i`: splitmix64 of the seed and the index, so trials are
/// independent streams and a study does not depend on how trials are spread over threads.
pub fn trial_rng(seed: u64, i: usize) -> StdRng {
    let mut z = seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    StdRng::seed_from_u64(z ^ (z >> 31))
}

/// One trial of the verification study with the identification poses `poses`.
pub fn run_trial(system: &System, poses: &[Pose], opts: &StudyOptions, i: usize) -> Trial {
    let mut rng = trial_rng(opts.seed, i);
    let truth = Truth::draw(system, opts.grasp_sigma_mm, opts.wrist_sigma_deg, &mut rng);
    let nominal_uv = system.nominal_uv();
    // Common random numbers: "before" and "after" see the same arm errors, so their
    // difference is the self-calibration's and not the draw's.
    let eval_seed: u64 = rng.random();
    let eval = |command: &[[f64; 2]], sigma: &[f64; 3]| {
        let mut r = StdRng::seed_from_u64(eval_seed);
        reference_accuracy(system, command, &truth.surface_mm, sigma, &mut r).unwrap_or_default()
    };
    let nominal = eval(&nominal_uv, &opts.nominal_arm_sigma_mm);
    let before = eval(&nominal_uv, &opts.arm_sigma_mm);
    let noise = Noise {
        arm_sigma_mm: opts.arm_sigma_mm,
        encoder_sigma_deg: opts.encoder_sigma_deg,
    };
    let fitted = simulate_readings(system, &truth, poses, &noise, &mut rng).and_then(|readings| {
        let problem = Problem::new(system, &readings, &opts.identify)?;
        identify(&problem)
    });
    match fitted {
        Ok(id) => {
            let n = system.arms.len();
            let uv: Vec<[f64; 2]> = (0..n).map(|k| Problem::uv(&id.x, k)).collect();
            let grasp = (0..n)
                .flat_map(|k| {
                    [
                        (uv[k][0] - truth.surface_mm[k][0]).abs(),
                        (uv[k][1] - truth.surface_mm[k][1]).abs(),
                    ]
                })
                .sum::<f64>()
                / (2 * n) as f64;
            let wrist = (0..n)
                .map(|k| (id.x[2 * n + k] - truth.wrist_offset_deg[k]).abs())
                .sum::<f64>()
                / n as f64;
            Trial {
                nominal,
                before,
                after: Some(eval(&uv, &opts.arm_sigma_mm)),
                grasp_deviation_mm: Some(grasp),
                wrist_deviation_deg: Some(wrist),
                r_sc: Some(id.r_sc),
                error: None,
            }
        }
        Err(e) => Trial {
            nominal,
            before,
            after: None,
            grasp_deviation_mm: None,
            wrist_deviation_deg: None,
            r_sc: None,
            error: Some(e.to_string()),
        },
    }
}

/// Box-plot statistics (Figures 6-16, 6-17): quartiles, whiskers at the last value within
/// 1.5 interquartile ranges, and the values beyond them.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BoxStats {
    pub n: usize,
    pub mean: f64,
    pub min: f64,
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub max: f64,
    pub whisker_low: f64,
    pub whisker_high: f64,
    pub outliers: Vec<f64>,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

impl BoxStats {
    pub fn of(values: &[f64]) -> BoxStats {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return BoxStats::default();
        }
        v.sort_by(f64::total_cmp);
        let (q1, q3) = (quantile(&v, 0.25), quantile(&v, 0.75));
        let iqr = q3 - q1;
        let (lo, hi) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
        BoxStats {
            n: v.len(),
            mean: v.iter().sum::<f64>() / v.len() as f64,
            min: v[0],
            q1,
            median: quantile(&v, 0.5),
            q3,
            max: v[v.len() - 1],
            whisker_low: v.iter().copied().find(|&x| x >= lo).unwrap_or(v[0]),
            whisker_high: v
                .iter()
                .rev()
                .copied()
                .find(|&x| x <= hi)
                .unwrap_or(v[v.len() - 1]),
            outliers: v.iter().copied().filter(|&x| x < lo || x > hi).collect(),
        }
    }
}

/// One model case of Table 6-3 over the trials: the averages and the distributions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseSummary {
    pub ap_mean_mm: f64,
    pub ap_max_mm: f64,
    pub ao_mean_deg: f64,
    pub ao_max_deg: f64,
    pub distribution: CaseDistribution,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseDistribution {
    pub ap_mean_mm: BoxStats,
    pub ap_max_mm: BoxStats,
    pub ao_mean_deg: BoxStats,
    pub ao_max_deg: BoxStats,
}

pub fn summarize_case(list: &[ObjectAccuracy]) -> CaseSummary {
    let m = mean_accuracy(list);
    let pick =
        |f: fn(&ObjectAccuracy) -> f64| BoxStats::of(&list.iter().map(f).collect::<Vec<_>>());
    CaseSummary {
        ap_mean_mm: m.ap_mean_mm,
        ap_max_mm: m.ap_max_mm,
        ao_mean_deg: m.ao_mean_deg,
        ao_max_deg: m.ao_max_deg,
        distribution: CaseDistribution {
            ap_mean_mm: pick(|a| a.ap_mean_mm),
            ap_max_mm: pick(|a| a.ap_max_mm),
            ao_mean_deg: pick(|a| a.ao_mean_deg),
            ao_max_deg: pick(|a| a.ao_max_deg),
        },
    }
}

/// Runs `opts.trials` trials through `runner`, in trial order; `None` when the runner was
/// cancelled. A trial lost with a worker thread is a failed trial that says so.
pub fn run_study(
    system: &System,
    poses: &[Pose],
    opts: &StudyOptions,
    runner: &dyn Runner,
) -> Option<Vec<Trial>> {
    let trials = crate::runner::map(runner, opts.trials, &|i| run_trial(system, poses, opts, i));
    if runner.cancelled() {
        return None;
    }
    Some(
        trials
            .into_iter()
            .map(|t| {
                t.unwrap_or_else(|| Trial {
                    nominal: Default::default(),
                    before: Default::default(),
                    after: None,
                    grasp_deviation_mm: None,
                    wrist_deviation_deg: None,
                    r_sc: None,
                    error: Some("the trial's worker thread failed".into()),
                })
            })
            .collect(),
    )
}
