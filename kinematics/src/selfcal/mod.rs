//! Self-calibration of the handling system (thesis section 6): PARAGRIP arms holding one
//! object find the real grasp points and wrist-joint offsets from their redundant sensors.
//!
//! - [`system`]: the handling system (arms on a frame, the object and its contact planes), JSON
//!   and the built-in geometry;
//! - [`object`]: direct kinematics of the object orientation through the frame H (eq. 6.3-6.14)
//!   and inverse kinematics of the wrist-joint angle (eq. 6.15-6.21);
//! - [`identify`]: the residual R_sc (eq. 6.27-6.34), Nelder-Mead and least squares;
//! - [`observability`]: O1 of object poses and pose selection with the alpha_S factor
//!   (eq. 6.35-6.38);
//! - [`accuracy`]: object position and orientation accuracy (eq. 6.39-6.44);
//! - [`montecarlo`]: the verification study (6.6).
//!
//! The report functions here build the JSON of `paracal selfcal identify|simulate --json`,
//! which the server's jobs return unchanged.

pub mod accuracy;
pub mod identify;
pub mod montecarlo;
pub mod object;
pub mod observability;
pub mod system;

use std::collections::BTreeMap;
use std::fmt;

use nalgebra::{DMatrix, Vector3};
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::campaign::ObjectPoseReading;
use accuracy::{mean_accuracy, reference_accuracy, ObjectAccuracy};
use identify::{identify, parameter_names, PoseReading, Problem, SelfcalIdentifyOptions, Solver};
use montecarlo::{
    run_study, simulate_readings, summarize_case, BoxStats, CaseSummary, Noise, StudyOptions, Truth,
};
use object::Pose;
use observability::{PoseSetQuality, Selection};
use system::{PoseSpec, System};

/// Why a self-calibration could not be done.
#[derive(Debug, Clone, PartialEq)]
pub enum SelfcalError {
    /// The system description is invalid (names the field).
    System(String),
    /// The readings are unusable (names the line or pose).
    Input(String),
    /// The geometry cannot identify the parameters (singular poses, common tangent).
    Geometry(String),
    /// The solver failed.
    Failed(String),
    /// The caller's runner was cancelled before every trial had run.
    Cancelled,
}

impl fmt::Display for SelfcalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SelfcalError::System(m) => write!(f, "system: {m}"),
            SelfcalError::Input(m) => write!(f, "readings: {m}"),
            SelfcalError::Geometry(m) => write!(f, "not identifiable: {m}"),
            SelfcalError::Failed(m) => write!(f, "identification failed: {m}"),
            SelfcalError::Cancelled => write!(f, "the study was cancelled"),
        }
    }
}

impl std::error::Error for SelfcalError {}

/// The rows of a self-calibration file (DATA.md, second table) as pose readings in the
/// system's arm order; every pose needs a row for every arm.
pub fn readings_from_rows(
    system: &System,
    rows: &[ObjectPoseReading],
) -> Result<Vec<PoseReading>, SelfcalError> {
    let index: BTreeMap<&str, usize> = system
        .arms
        .iter()
        .enumerate()
        .map(|(k, a)| (a.label.as_str(), k))
        .collect();
    let labels = || {
        system
            .arms
            .iter()
            .map(|a| a.label.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut order: Vec<String> = Vec::new();
    let mut by_pose: BTreeMap<String, Vec<Option<&ObjectPoseReading>>> = BTreeMap::new();
    for r in rows {
        let k = *index.get(r.arm.as_str()).ok_or_else(|| {
            SelfcalError::Input(format!(
                "line {}, column arm: arm '{}' is not in the system (arms {})",
                r.line,
                r.arm,
                labels()
            ))
        })?;
        let slot = by_pose.entry(r.pose.clone()).or_insert_with(|| {
            order.push(r.pose.clone());
            vec![None; system.arms.len()]
        });
        slot[k] = Some(r);
    }
    order
        .iter()
        .map(|pose| {
            let slot = &by_pose[pose];
            let missing: Vec<&str> = system
                .arms
                .iter()
                .zip(slot)
                .filter(|(_, r)| r.is_none())
                .map(|(a, _)| a.label.as_str())
                .collect();
            if !missing.is_empty() {
                return Err(SelfcalError::Input(format!(
                    "pose {pose}: no row for arm(s) {} (every object pose needs a row for each \
                     arm holding the object)",
                    missing.join(", ")
                )));
            }
            let rows: Vec<&ObjectPoseReading> = slot.iter().flatten().copied().collect();
            Ok(PoseReading {
                pose: pose.clone(),
                joints: rows
                    .iter()
                    .map(|r| r.joints_deg.map(f64::to_radians))
                    .collect(),
                alpha_r: rows.iter().map(|r| r.alpha_r_deg.to_radians()).collect(),
            })
        })
        .collect()
}

/// A self-calibration file (DATA.md) of the readings.
pub fn write_poses_csv(system: &System, readings: &[PoseReading]) -> String {
    let mut out = String::from("pose,arm,phi0_deg,phi1_deg,phi4_deg,alpha_r_deg\n");
    for r in readings {
        for (k, arm) in system.arms.iter().enumerate() {
            let q = r.joints[k].map(f64::to_degrees);
            out.push_str(&format!(
                "{},{},{:.9},{:.9},{:.9},{:.9}\n",
                r.pose,
                arm.label,
                q[0],
                q[1],
                q[2],
                r.alpha_r[k].to_degrees()
            ));
        }
    }
    out
}

/// A contact plane for drawing, object frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneView {
    pub name: String,
    pub point_mm: [f64; 3],
    pub normal: [f64; 3],
    /// The surface axes of the (u, v) coordinates.
    pub u: [f64; 3],
    pub v: [f64; 3],
}

/// The object for drawing: box centred on the object frame and its contact planes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectView {
    pub size_mm: [f64; 3],
    pub planes: Vec<PlaneView>,
}

fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

pub fn object_view(system: &System) -> ObjectView {
    let mut planes: Vec<PlaneView> = Vec::new();
    for p in &system.spec.object.planes {
        let plane = system::Plane::new(Vector3::from(p.point_mm), Vector3::from(p.normal));
        planes.push(PlaneView {
            name: p.name.clone(),
            point_mm: p.point_mm,
            normal: arr(&plane.normal),
            u: arr(&plane.u),
            v: arr(&plane.v),
        });
    }
    ObjectView {
        size_mm: system.spec.object.size_mm,
        planes,
    }
}

/// Object accuracy at the reference poses: nominal arm models and grasp points, calibrated
/// arms with nominal grasp points, and with self-calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AccuracyCases<T> {
    pub nominal: T,
    pub before: T,
    pub after: T,
}

/// One arm's identified contact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmResult {
    pub arm: String,
    pub model: String,
    pub plane: String,
    /// Surface coordinates (u, v) on the plane, mm.
    pub surface_nominal_mm: [f64; 2],
    pub surface_mm: [f64; 2],
    pub surface_sd_mm: [f64; 2],
    /// Grasp point b_i (the TCP) in the object frame, mm.
    pub grasp_nominal_mm: [f64; 3],
    pub grasp_mm: [f64; 3],
    pub grasp_sd_mm: [f64; 3],
    /// Contact point on the plane (b_i minus l_WJ along the normal), mm.
    pub contact_mm: [f64; 3],
    pub wrist_offset_deg: f64,
    pub wrist_offset_sd_deg: f64,
    /// Smallest alpha_S of this arm over the poses (deg).
    pub min_alpha_s_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualReport {
    /// R_sc of eq. 6.34 (R_alpha in deg / 9 + R_TCP in m).
    pub r_sc: f64,
    /// R_alpha of eq. 6.29, deg.
    pub r_alpha_deg: f64,
    /// R_TCP of eq. 6.30, m.
    pub r_tcp_m: f64,
    pub rms_alpha_deg: f64,
    pub rms_distance_mm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecommendedPoses {
    pub quality: PoseSetQuality,
    pub poses: Vec<PoseSpec>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Correlation {
    pub parameters: Vec<String>,
    pub matrix: Vec<Vec<f64>>,
}

/// Result of `paracal selfcal identify --json` and of the `selfcal_identify` job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelfcalIdentifyReport {
    pub kind: String,
    pub system: String,
    pub solver: Solver,
    pub poses: usize,
    pub arms: Vec<ArmResult>,
    pub residual: ResidualReport,
    /// Predicted at the reference poses: the identified grasp points (drawn from their
    /// uncertainty) taken as the truth, the arms with the system's accuracies (Table 6-2).
    pub accuracy: AccuracyCases<ObjectAccuracy>,
    /// O1 and alpha_S of the poses given.
    pub observability: PoseSetQuality,
    /// The poses the exchange algorithm proposes (O1 with the alpha_S factor).
    pub recommended_poses: RecommendedPoses,
    pub correlation: Correlation,
    pub object: ObjectView,
    pub iterations: usize,
    pub evaluations: usize,
    pub warnings: Vec<String>,
    /// Time of the identification (solver and statistics), ms; set by the caller.
    pub elapsed_ms: f64,
}

/// Number of draws behind the predicted accuracy of an identification.
const ACCURACY_DRAWS: usize = 200;

/// Identifies and reports, from the rows of a self-calibration file.
pub fn identify_report(
    system: &System,
    rows: &[ObjectPoseReading],
    opts: &SelfcalIdentifyOptions,
) -> Result<SelfcalIdentifyReport, SelfcalError> {
    let readings = readings_from_rows(system, rows)?;
    let problem = Problem::new(system, &readings, opts)?;
    let id = identify(&problem)?;
    let n = system.arms.len();
    let sd = |i: usize| id.covariance[(i, i)].max(0.0).sqrt();
    let mut warnings = Vec::new();
    for (name, s) in problem.pose_names.iter().zip(&problem.min_alpha_s_deg) {
        if *s < 20.0 {
            warnings.push(format!(
                "pose {name}: alpha_S = {s:.1} deg, below the 20 deg the thesis keeps from the \
                 wrist singularity (6.4)"
            ));
        }
    }
    let mut arms = Vec::with_capacity(n);
    for (k, arm) in system.arms.iter().enumerate() {
        let uv = Problem::uv(&id.x, k);
        let cov_uv = id.covariance.view((2 * k, 2 * k), (2, 2)).into_owned();
        let basis = DMatrix::from_columns(&[
            nalgebra::DVector::from_column_slice(arm.plane.u.as_slice()),
            nalgebra::DVector::from_column_slice(arm.plane.v.as_slice()),
        ]);
        let cov_b = &basis * cov_uv * basis.transpose();
        let b = arm.grasp_point(uv);
        let min_s = problem_min_alpha_s(&problem, k);
        arms.push(ArmResult {
            arm: arm.label.clone(),
            model: arm.model_name().to_string(),
            plane: arm.plane_name.clone(),
            surface_nominal_mm: arm.nominal_uv,
            surface_mm: uv,
            surface_sd_mm: [sd(2 * k), sd(2 * k + 1)],
            grasp_nominal_mm: arr(&arm.grasp_point(arm.nominal_uv)),
            grasp_mm: arr(&b),
            grasp_sd_mm: [0, 1, 2].map(|i| cov_b[(i, i)].max(0.0).sqrt()),
            contact_mm: arr(&(b - arm.plane.normal * arm.wrist_offset_mm)),
            wrist_offset_deg: id.x[2 * n + k],
            wrist_offset_sd_deg: sd(2 * n + k),
            min_alpha_s_deg: min_s,
        });
    }
    let m = id.residuals.alpha_deg.len().max(1) as f64;
    let md = id.residuals.distance_mm.len().max(1) as f64;
    let residual = ResidualReport {
        r_sc: id.r_sc,
        r_alpha_deg: id.residuals.r_alpha_deg(),
        r_tcp_m: id.residuals.r_tcp_m(),
        rms_alpha_deg: id.residuals.r_alpha_deg() / m.sqrt(),
        rms_distance_mm: (id.residuals.distance_mm.iter().map(|d| d * d).sum::<f64>() / md).sqrt(),
    };
    let accuracy = predicted_accuracy(system, &id.x, &id.covariance)?;
    let poses_given: Vec<Pose> = readings_pose_estimates(system, &readings);
    let observability = observability::pose_set_quality(system, &poses_given).unwrap_or(
        observability::PoseSetQuality {
            o1: 0.0,
            min_alpha_s_deg: problem
                .min_alpha_s_deg
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min),
            alpha_factor: 1.0,
        },
    );
    let recommended = recommend(system, 12)?;
    let names = parameter_names(system);
    let corr = (0..id.x.len())
        .map(|i| {
            (0..id.x.len())
                .map(|j| {
                    let d = (sd(i) * sd(j)).max(1e-300);
                    id.covariance[(i, j)] / d
                })
                .collect()
        })
        .collect();
    Ok(SelfcalIdentifyReport {
        kind: "selfcal_identify".into(),
        system: system.spec.name.clone(),
        solver: id.solver,
        poses: readings.len(),
        arms,
        residual,
        accuracy,
        observability,
        recommended_poses: RecommendedPoses {
            quality: recommended.quality.clone(),
            poses: recommended.poses.iter().map(Pose::to_spec).collect(),
        },
        correlation: Correlation {
            parameters: names,
            matrix: corr,
        },
        object: object_view(system),
        iterations: id.iterations,
        evaluations: id.evaluations,
        warnings,
        elapsed_ms: 0.0,
    })
}

fn problem_min_alpha_s(problem: &Problem, k: usize) -> f64 {
    // per-arm minimum over poses, at the nominal grasp points
    problem
        .per_arm_alpha_s_deg
        .iter()
        .map(|p| p[k])
        .fold(f64::INFINITY, f64::min)
}

/// The object poses of the readings, by the direct kinematics at the nominal grasp points
/// (for the observability of the set actually measured).
fn readings_pose_estimates(system: &System, readings: &[PoseReading]) -> Vec<Pose> {
    let b: Vec<Vector3<f64>> = system
        .arms
        .iter()
        .map(|a| a.grasp_point(a.nominal_uv))
        .collect();
    readings
        .iter()
        .filter_map(|r| {
            let tcps: Vec<Vector3<f64>> = system
                .arms
                .iter()
                .zip(&r.joints)
                .map(|(a, q)| a.tcp(&a.calibrated, q))
                .collect();
            object::object_pose(&tcps, &b)
        })
        .collect()
}

/// Expected object accuracy at the reference poses after an identification: the truth drawn
/// from N(x, covariance), the arms with the system's accuracies.
fn predicted_accuracy(
    system: &System,
    x: &[f64],
    cov: &DMatrix<f64>,
) -> Result<AccuracyCases<ObjectAccuracy>, SelfcalError> {
    let n = system.arms.len();
    let cuv = cov.view((0, 0), (2 * n, 2 * n)).into_owned();
    let l = cuv
        .clone()
        .cholesky()
        .map(|c| c.l())
        .unwrap_or_else(|| DMatrix::zeros(2 * n, 2 * n));
    let mut rng = StdRng::seed_from_u64(1);
    let identified: Vec<[f64; 2]> = (0..n).map(|k| Problem::uv(x, k)).collect();
    let nominal = system.nominal_uv();
    let acc = &system.spec.accuracy;
    let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..ACCURACY_DRAWS {
        let z = nalgebra::DVector::from_fn(2 * n, |_, _| accuracy::std_normal(&mut rng));
        let d = &l * z;
        let truth: Vec<[f64; 2]> = (0..n)
            .map(|k| [identified[k][0] + d[2 * k], identified[k][1] + d[2 * k + 1]])
            .collect();
        let seed: u64 = rand::Rng::random(&mut rng);
        let eval = |command: &[[f64; 2]], sigma: &[f64; 3]| {
            let mut r = StdRng::seed_from_u64(seed);
            reference_accuracy(system, command, &truth, sigma, &mut r)
        };
        let fail = || SelfcalError::Failed("object pose undefined at a reference pose".into());
        a.push(eval(&nominal, &acc.nominal_mm).ok_or_else(fail)?);
        b.push(eval(&nominal, &acc.calibrated_mm).ok_or_else(fail)?);
        c.push(eval(&identified, &acc.calibrated_mm).ok_or_else(fail)?);
    }
    Ok(AccuracyCases {
        nominal: mean_accuracy(&a),
        before: mean_accuracy(&b),
        after: mean_accuracy(&c),
    })
}

/// The recommended identification poses: O1 with the alpha_S factor (6.4).
pub fn recommend(system: &System, count: usize) -> Result<Selection, SelfcalError> {
    let cands = observability::candidates(system);
    observability::select(&cands, count, true)
}

/// Which identification poses a study uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseSet {
    /// The system's manually chosen, evenly spread set (Figure 6-10).
    Manual,
    /// Selected by O1 alone (Figure 6-8).
    Observability,
    /// Selected by O1 with the alpha_S factor (Figure 6-9).
    ObservabilityAlpha,
}

impl PoseSet {
    pub fn parse(s: &str) -> Option<PoseSet> {
        match s {
            "manual" => Some(PoseSet::Manual),
            "observability" => Some(PoseSet::Observability),
            "observability-alpha" => Some(PoseSet::ObservabilityAlpha),
            _ => None,
        }
    }
}

/// The identification poses of a study.
pub fn study_poses(system: &System, set: PoseSet, count: usize) -> Result<Vec<Pose>, SelfcalError> {
    match set {
        PoseSet::Manual => {
            if system.identification_poses.len() < 3 {
                return Err(SelfcalError::System(format!(
                    "identification_poses: {} pose(s), at least 3 are needed",
                    system.identification_poses.len()
                )));
            }
            Ok(system.identification_poses.clone())
        }
        PoseSet::Observability | PoseSet::ObservabilityAlpha => {
            let cands = observability::candidates(system);
            Ok(observability::select(&cands, count, set == PoseSet::ObservabilityAlpha)?.poses)
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudySettings {
    pub grasp_sigma_mm: f64,
    pub wrist_sigma_deg: f64,
    pub encoder_sigma_deg: [f64; 4],
    pub arm_sigma_mm: [f64; 3],
    pub nominal_arm_sigma_mm: [f64; 3],
}

/// Per-trial values, in trial order (null where the identification failed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Samples {
    pub nominal_ap_mean_mm: Vec<f64>,
    pub before_ap_mean_mm: Vec<f64>,
    pub after_ap_mean_mm: Vec<Option<f64>>,
    pub nominal_ao_mean_deg: Vec<f64>,
    pub before_ao_mean_deg: Vec<f64>,
    pub after_ao_mean_deg: Vec<Option<f64>>,
    pub grasp_deviation_mm: Vec<Option<f64>>,
    pub wrist_deviation_deg: Vec<Option<f64>>,
    pub r_sc: Vec<Option<f64>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Improvement {
    /// before / after of the mean position accuracy.
    pub ap_mean: f64,
    pub ap_max: f64,
    pub ao_mean: f64,
    pub ao_max: f64,
}

/// Result of `paracal selfcal simulate --json` and of the `selfcal_simulate` job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimulationReport {
    pub kind: String,
    pub system: String,
    pub arms: usize,
    pub trials: usize,
    pub seed: u64,
    pub solver: Solver,
    pub pose_set: PoseSet,
    pub identification_poses: Vec<PoseSpec>,
    pub pose_set_quality: PoseSetQuality,
    pub settings: StudySettings,
    pub accuracy: AccuracyCases<CaseSummary>,
    pub improvement: Improvement,
    pub grasp_deviation_mm: BoxStats,
    pub wrist_deviation_deg: BoxStats,
    pub r_sc: BoxStats,
    pub failed_trials: usize,
    pub first_failure: Option<String>,
    pub samples: Samples,
    pub object: ObjectView,
    /// Nominal grasp points per arm (object frame, mm), for drawing.
    pub nominal_grasp_mm: Vec<[f64; 3]>,
    /// Time of the study, ms; set by the caller.
    pub elapsed_ms: f64,
}

/// Runs the verification study and reports it.
pub fn simulate_report(
    system: &System,
    opts: &StudyOptions,
    pose_set: PoseSet,
    runner: &dyn crate::runner::Runner,
) -> Result<SimulationReport, SelfcalError> {
    if opts.trials == 0 {
        return Err(SelfcalError::Input("trials: at least 1".into()));
    }
    let poses = study_poses(system, pose_set, 12)?;
    let quality = observability::pose_set_quality(system, &poses)?;
    let trials = run_study(system, &poses, opts, runner).ok_or(SelfcalError::Cancelled)?;
    let nominal: Vec<ObjectAccuracy> = trials.iter().map(|t| t.nominal).collect();
    let before: Vec<ObjectAccuracy> = trials.iter().map(|t| t.before).collect();
    let after: Vec<ObjectAccuracy> = trials.iter().filter_map(|t| t.after).collect();
    let flat = |v: Vec<Option<f64>>| v.into_iter().flatten().collect::<Vec<f64>>();
    let grasp: Vec<Option<f64>> = trials.iter().map(|t| t.grasp_deviation_mm).collect();
    let wrist: Vec<Option<f64>> = trials.iter().map(|t| t.wrist_deviation_deg).collect();
    let r_sc: Vec<Option<f64>> = trials.iter().map(|t| t.r_sc).collect();
    let failed = trials.iter().filter(|t| t.after.is_none()).count();
    // With no trial identified there is no "after" to summarise: zeros and an infinite
    // improvement would read as a result.
    if after.is_empty() {
        return Err(SelfcalError::Failed(format!(
            "every one of the {} trial(s) failed; the first: {}",
            trials.len(),
            trials
                .iter()
                .find_map(|t| t.error.clone())
                .unwrap_or_else(|| "no reason given".into())
        )));
    }
    let summary = AccuracyCases {
        nominal: summarize_case(&nominal),
        before: summarize_case(&before),
        after: summarize_case(&after),
    };
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::INFINITY };
    let improvement = Improvement {
        ap_mean: ratio(summary.before.ap_mean_mm, summary.after.ap_mean_mm),
        ap_max: ratio(summary.before.ap_max_mm, summary.after.ap_max_mm),
        ao_mean: ratio(summary.before.ao_mean_deg, summary.after.ao_mean_deg),
        ao_max: ratio(summary.before.ao_max_deg, summary.after.ao_max_deg),
    };
    Ok(SimulationReport {
        kind: "selfcal_simulate".into(),
        system: system.spec.name.clone(),
        arms: system.arms.len(),
        trials: opts.trials,
        seed: opts.seed,
        solver: opts.identify.solver,
        pose_set,
        identification_poses: poses.iter().map(Pose::to_spec).collect(),
        pose_set_quality: quality,
        settings: StudySettings {
            grasp_sigma_mm: opts.grasp_sigma_mm,
            wrist_sigma_deg: opts.wrist_sigma_deg,
            encoder_sigma_deg: opts.encoder_sigma_deg,
            arm_sigma_mm: opts.arm_sigma_mm,
            nominal_arm_sigma_mm: opts.nominal_arm_sigma_mm,
        },
        accuracy: summary,
        improvement,
        grasp_deviation_mm: BoxStats::of(&flat(grasp.clone())),
        wrist_deviation_deg: BoxStats::of(&flat(wrist.clone())),
        r_sc: BoxStats::of(&flat(r_sc.clone())),
        failed_trials: failed,
        first_failure: trials.iter().find_map(|t| t.error.clone()),
        samples: Samples {
            nominal_ap_mean_mm: nominal.iter().map(|a| a.ap_mean_mm).collect(),
            before_ap_mean_mm: before.iter().map(|a| a.ap_mean_mm).collect(),
            after_ap_mean_mm: trials
                .iter()
                .map(|t| t.after.map(|a| a.ap_mean_mm))
                .collect(),
            nominal_ao_mean_deg: nominal.iter().map(|a| a.ao_mean_deg).collect(),
            before_ao_mean_deg: before.iter().map(|a| a.ao_mean_deg).collect(),
            after_ao_mean_deg: trials
                .iter()
                .map(|t| t.after.map(|a| a.ao_mean_deg))
                .collect(),
            grasp_deviation_mm: grasp,
            wrist_deviation_deg: wrist,
            r_sc,
        },
        object: object_view(system),
        nominal_grasp_mm: system
            .arms
            .iter()
            .map(|a| arr(&a.grasp_point(a.nominal_uv)))
            .collect(),
        elapsed_ms: 0.0,
    })
}

/// The truth of a simulated measurement set, as `--truth-out` writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthReport {
    pub arms: Vec<TruthArm>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthArm {
    pub arm: String,
    pub surface_mm: [f64; 2],
    pub grasp_mm: [f64; 3],
    pub wrist_offset_deg: f64,
}

/// One simulated measurement set (for `identify` to round-trip): the truth drawn with the
/// study's tolerances and the readings at the chosen identification poses.
pub fn simulate_measurement_set(
    system: &System,
    opts: &StudyOptions,
    pose_set: PoseSet,
) -> Result<(TruthReport, Vec<PoseReading>), SelfcalError> {
    let poses = study_poses(system, pose_set, 12)?;
    let mut rng = StdRng::seed_from_u64(opts.seed);
    let truth = Truth::draw(system, opts.grasp_sigma_mm, opts.wrist_sigma_deg, &mut rng);
    let noise = Noise {
        arm_sigma_mm: opts.arm_sigma_mm,
        encoder_sigma_deg: opts.encoder_sigma_deg,
    };
    let readings = simulate_readings(system, &truth, &poses, &noise, &mut rng)?;
    let report = TruthReport {
        arms: system
            .arms
            .iter()
            .enumerate()
            .map(|(k, a)| TruthArm {
                arm: a.label.clone(),
                surface_mm: truth.surface_mm[k],
                grasp_mm: arr(&a.grasp_point(truth.surface_mm[k])),
                wrist_offset_deg: truth.wrist_offset_deg[k],
            })
            .collect(),
    };
    Ok((report, readings))
}

/// Reads a self-calibration file and identifies: what `paracal selfcal identify` and the
/// `selfcal_identify` job compute. File errors name their line and column.
pub fn identify_csv(
    system: &System,
    csv: &str,
    solver: Solver,
) -> Result<SelfcalIdentifyReport, SelfcalError> {
    let rows = crate::campaign::parse_selfcal(csv).map_err(|errors| {
        let mut msg = format!("{} error(s) in the file", errors.len());
        for e in errors.iter().take(50) {
            msg.push_str(&format!("\n  {e}"));
        }
        if errors.len() > 50 {
            msg.push_str(&format!("\n  ... and {} more", errors.len() - 50));
        }
        SelfcalError::Input(msg)
    })?;
    let opts = SelfcalIdentifyOptions {
        solver,
        ..Default::default()
    };
    identify_report(system, &rows, &opts)
}

/// A study as chosen on the command line or in a job's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StudyChoice {
    pub trials: usize,
    pub seed: u64,
    pub solver: Solver,
    pub pose_set: PoseSet,
    /// Arm accuracy (mm per direction) for the identification and before/after; None: the
    /// system's calibrated accuracy.
    pub arm_sigma_mm: Option<[f64; 3]>,
    /// Identify with the nominal arm models' accuracy instead.
    pub nominal_arms: bool,
    /// Factor on the arm accuracy (one-factor-at-a-time sensitivity).
    pub arm_scale: f64,
    /// Factor on the encoder noise of Table 6-1.
    pub encoder_scale: f64,
}

impl StudyChoice {
    /// The thesis' study on `system` with this choice applied; an error names the field.
    pub fn options(&self, system: &System) -> Result<StudyOptions, String> {
        // A thousand times Table 6-1's noise (3 deg for drive 1) is far past any encoder;
        // beyond it the study only shows the solver failing.
        if !(self.arm_scale.is_finite() && (0.0..=1000.0).contains(&self.arm_scale)) {
            return Err(format!(
                "arm_scale {:?}: a factor from 0 to 1000",
                self.arm_scale
            ));
        }
        if !(self.encoder_scale.is_finite() && (0.0..=1000.0).contains(&self.encoder_scale)) {
            return Err(format!(
                "encoder_scale {:?}: a factor from 0 to 1000",
                self.encoder_scale
            ));
        }
        if self.trials > 100_000 {
            return Err(format!("trials {}: at most 100000", self.trials));
        }
        if let Some(s) = self.arm_sigma_mm {
            if !s.iter().all(|v| v.is_finite() && *v >= 0.0) {
                return Err("arm_sigma_mm: three standard deviations >= 0".into());
            }
        }
        let mut o = StudyOptions::thesis(system, self.trials, self.seed);
        o.identify.solver = self.solver;
        if let Some(s) = self.arm_sigma_mm {
            o.arm_sigma_mm = s;
        }
        if self.nominal_arms {
            o.arm_sigma_mm = system.spec.accuracy.nominal_mm;
        }
        o.arm_sigma_mm = o.arm_sigma_mm.map(|s| s * self.arm_scale);
        o.encoder_sigma_deg = o.encoder_sigma_deg.map(|s| s * self.encoder_scale);
        Ok(o)
    }
}
