//! The self-calibration job kinds (thesis section 6): `selfcal_identify` on the campaign's
//! self-calibration table and `selfcal_simulate`, the Monte Carlo verification study. Their
//! results are the JSON of `paracal selfcal identify --json` and `paracal selfcal simulate
//! --json` for the same input, built by the same `kinematics::selfcal` functions.

use std::time::Instant;

use kinematics::selfcal::identify::Solver;
use kinematics::selfcal::system::{builtin_spec, System, SystemSpec};
use kinematics::selfcal::{identify_csv, simulate_report, PoseSet, SelfcalError, StudyChoice};
use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;
use serde_json::{Map, Value};

use super::job_context::{JobContext, JobError};
use super::kinds::{
    only_keys as reject_unknown, param as get, stored, to_raw, CampaignInfo, JobKind,
};

/// The `system` parameter: a system description (the JSON of `paracal selfcal system`), or
/// the built-in system with `arms` arms when absent. Checked whole, so a bad system is a 422.
fn read_system(p: &Map<String, Value>) -> Result<SystemSpec, String> {
    let arms: usize = get(p, "arms")?.unwrap_or(3);
    let spec = match p.get("system") {
        None | Some(Value::Null) => {
            if arms != 3 && arms != 4 {
                return Err(format!("arms: {arms}: the built-in system has 3 or 4 arms"));
            }
            builtin_spec(arms)
        }
        Some(v) => serde_json::from_value::<SystemSpec>(v.clone())
            .map_err(|e| format!("system: {}", super::error::plain_serde(&e.to_string())))?,
    };
    System::new(spec.clone()).map_err(|e| e.to_string())?;
    Ok(spec)
}

fn system(spec: &SystemSpec) -> Result<System, JobError> {
    System::new(spec.clone()).map_err(|e| JobError::Failed(e.to_string()))
}

fn solver(p: &Map<String, Value>) -> Result<Solver, String> {
    let name: String = get(p, "solver")?.unwrap_or_else(|| "lm".into());
    Solver::parse(&name).ok_or_else(|| format!("solver: '{name}' is not one of lm, nm"))
}

// ---------------------------------------------------------------------------------------
// selfcal_identify
// ---------------------------------------------------------------------------------------

pub struct SelfcalIdentify;

#[derive(Debug, Serialize, Deserialize)]
struct IdentifyParams {
    system: SystemSpec,
    solver: Solver,
    /// The measurement set read; None: the campaign's latest self-calibration table.
    set: Option<i64>,
}

impl JobKind for SelfcalIdentify {
    fn name(&self) -> &'static str {
        "selfcal_identify"
    }

    fn description(&self) -> &'static str {
        "identify the grasp points and wrist-joint offsets of a handling system from the \
         campaign's self-calibration table (the result of `paracal selfcal identify --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "system",
                "the handling system (JSON of `paracal selfcal system`); default: built-in",
            ),
            (
                "arms",
                "arms of the built-in system when no system is given: 3 or 4",
            ),
            (
                "solver",
                "lm (weighted least squares, default) or nm (Nelder-Mead on R_sc)",
            ),
            (
                "set",
                "id of the self-calibration measurement set; default: the latest one",
            ),
        ]
    }

    fn prepare(
        &self,
        params: Map<String, Value>,
        campaign: &CampaignInfo,
    ) -> Result<Value, String> {
        reject_unknown(&params, &["system", "arms", "solver", "set"])?;
        let system = read_system(&params)?;
        let solver = solver(&params)?;
        let set: Option<i64> = get(&params, "set")?;
        if let Some(s) = set {
            if !campaign.sets.contains(&s) {
                return Err(format!(
                    "set: campaign {} has no measurement set {s}",
                    campaign.id
                ));
            }
        }
        if campaign.sets.is_empty() {
            return Err(format!(
                "campaign {} has no measurements yet: upload a self-calibration table \
                 (pose, arm, phi0_deg, phi1_deg, phi4_deg, alpha_r_deg)",
                campaign.id
            ));
        }
        serde_json::to_value(IdentifyParams {
            system,
            solver,
            set,
        })
        .map_err(|e| e.to_string())
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let p: IdentifyParams = stored(params)?;
        let system = system(&p.system)?;
        ctx.progress
            .step(0.05, "reading the self-calibration table")?;
        let tables = ctx.selfcal_sets();
        let (id, text) = match p.set {
            Some(want) => *tables.iter().find(|(id, _)| *id == want).ok_or_else(|| {
                JobError::Failed(format!(
                    "measurement set {want} is not a self-calibration table \
                     (pose, arm, phi0_deg, phi1_deg, phi4_deg, alpha_r_deg)"
                ))
            })?,
            None => *tables.last().ok_or_else(|| {
                JobError::Failed(
                    "the campaign has no self-calibration table (pose, arm, phi0_deg, \
                     phi1_deg, phi4_deg, alpha_r_deg): upload one"
                        .into(),
                )
            })?,
        };
        ctx.progress.step(
            0.2,
            format!(
                "identifying {} parameters from measurement set {id} ({})",
                3 * system.arms.len(),
                p.solver.as_str()
            ),
        )?;
        // Timed like the command line: the identification, not reading the file.
        let t = Instant::now();
        let mut report =
            identify_csv(&system, text, p.solver).map_err(|e| JobError::Failed(e.to_string()))?;
        report.elapsed_ms = t.elapsed().as_secs_f64() * 1e3;
        ctx.progress.step(0.95, "storing the result")?;
        to_raw(&report)
    }
}

// ---------------------------------------------------------------------------------------
// selfcal_simulate
// ---------------------------------------------------------------------------------------

pub struct SelfcalSimulate;

#[derive(Debug, Serialize, Deserialize)]
struct SimulateParams {
    system: SystemSpec,
    #[serde(flatten)]
    choice: StudyChoice,
}

impl JobKind for SelfcalSimulate {
    fn name(&self) -> &'static str {
        "selfcal_simulate"
    }

    fn description(&self) -> &'static str {
        "the Monte Carlo verification study of the self-calibration on a handling system (the \
         result of `paracal selfcal simulate --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "system",
                "the handling system (JSON of `paracal selfcal system`); default: built-in",
            ),
            (
                "arms",
                "arms of the built-in system when no system is given: 3 or 4",
            ),
            ("trials", "Monte Carlo trials, default 1000"),
            ("seed", "seed of the study, default 1"),
            ("solver", "lm (default) or nm"),
            (
                "pose_set",
                "manual (default), observability or observability-alpha",
            ),
            (
                "arm_sigma_mm",
                "arm accuracy [x, y, z] mm; default: the system's calibrated accuracy",
            ),
            (
                "nominal_arms",
                "true: identify with the nominal arm models' accuracy",
            ),
            ("arm_scale", "factor on the arm accuracy, default 1"),
            (
                "encoder_scale",
                "factor on the encoder noise of Table 6-1, default 1",
            ),
        ]
    }

    fn prepare(
        &self,
        params: Map<String, Value>,
        _campaign: &CampaignInfo,
    ) -> Result<Value, String> {
        reject_unknown(
            &params,
            &[
                "system",
                "arms",
                "trials",
                "seed",
                "solver",
                "pose_set",
                "arm_sigma_mm",
                "nominal_arms",
                "arm_scale",
                "encoder_scale",
            ],
        )?;
        let spec = read_system(&params)?;
        let pose_set_name: String = get(&params, "pose_set")?.unwrap_or_else(|| "manual".into());
        let pose_set = PoseSet::parse(&pose_set_name).ok_or_else(|| {
            format!(
                "pose_set: '{pose_set_name}' is not one of manual, observability, \
                 observability-alpha"
            )
        })?;
        let choice = StudyChoice {
            trials: get(&params, "trials")?.unwrap_or(1000),
            seed: get(&params, "seed")?.unwrap_or(1),
            solver: solver(&params)?,
            pose_set,
            arm_sigma_mm: get(&params, "arm_sigma_mm")?,
            nominal_arms: get(&params, "nominal_arms")?.unwrap_or(false),
            arm_scale: get(&params, "arm_scale")?.unwrap_or(1.0),
            encoder_scale: get(&params, "encoder_scale")?.unwrap_or(1.0),
        };
        if choice.trials == 0 {
            return Err("trials: at least 1".into());
        }
        if choice.nominal_arms && choice.arm_sigma_mm.is_some() {
            return Err("nominal_arms: give either nominal_arms or arm_sigma_mm".into());
        }
        let system = System::new(spec.clone()).map_err(|e| e.to_string())?;
        choice.options(&system)?;
        serde_json::to_value(SimulateParams {
            system: spec,
            choice,
        })
        .map_err(|e| e.to_string())
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let p: SimulateParams = stored(params)?;
        let system = system(&p.system)?;
        let opts = p.choice.options(&system).map_err(JobError::Failed)?;
        ctx.progress.step(
            0.05,
            format!("running {} trials on {}", p.choice.trials, system.spec.name),
        )?;
        let t = Instant::now();
        // Cancelled between any two trials.
        let threads = crate::parallel::Threads::default().with_cancel(ctx.progress.cancel_flag());
        let mut report =
            simulate_report(&system, &opts, p.choice.pose_set, &threads).map_err(|e| match e {
                SelfcalError::Cancelled => JobError::Cancelled,
                e => JobError::Failed(e.to_string()),
            })?;
        report.elapsed_ms = t.elapsed().as_secs_f64() * 1e3;
        ctx.progress.step(0.95, "storing the result")?;
        to_raw(&report)
    }
}
