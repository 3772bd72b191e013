//! The stiffness job kinds (issue 3): `gravity_map`, `influence`, `loadcases` and
//! `stiffness_identify` (its load tests come with the job, default Table 9-6). They need no
//! measurements (the model is the PARAGRIP arm of thesis Table 9-4), so they run on any
//! campaign; the result is exactly `paracal stiffness gravity-map --json` (`influence
//! --json`, `loadcases --json`) for the same parameters, built by the same functions of
//! `kinematics::stiffness::studies`. Poses and samples run on the machine's cores through
//! [`crate::parallel::Threads`], which the job's cancel flag stops between any two of them;
//! progress is reported every chunk.

use std::sync::atomic::Ordering;

use kinematics::stiffness::arm::ArmStiffness;
use kinematics::stiffness::studies::{
    gravity_map, identify_report, influence_report, load_cases_report, GravityMapRequest,
    InfluenceRequest, StiffnessIdentifyRequest, StudyProgress, WorkspaceDeg,
};
use serde_json::value::RawValue;
use serde_json::{Map, Value};

use super::job_context::{JobContext, JobError};
use super::kinds::{
    only_keys as reject_unknown, param as get, stored, to_raw, CampaignInfo, JobKind,
};

/// Runs a study on the machine's cores, cancelled between any two poses or samples by the
/// job's cancel flag (through the runner), its progress reported to the job; the report is
/// the job's result.
fn run_study<T: serde::Serialize>(
    ctx: &JobContext,
    start: &str,
    what: &'static str,
    study: impl FnOnce(&crate::parallel::Threads, StudyProgress) -> Option<T>,
) -> Result<Box<RawValue>, JobError> {
    ctx.progress.step(0.02, start)?;
    let cancel = ctx.progress.cancel_flag();
    let threads = crate::parallel::Threads::default().with_cancel(cancel.clone());
    let tell = |done: usize, total: usize| {
        let f = 0.05 + 0.9 * done as f64 / total.max(1) as f64;
        // A cancel seen here is the runner's too: the study stops at its next pose.
        let _ = ctx.progress.step(f, format!("{what} {done} of {total}"));
    };
    let report = study(&threads, &tell).ok_or_else(|| {
        if cancel.load(Ordering::SeqCst) {
            JobError::Cancelled
        } else {
            JobError::Failed(format!("the {what} did not finish"))
        }
    })?;
    ctx.progress.step(0.97, "storing the result")?;
    to_raw(&report)
}

// ---------------------------------------------------------------------------------------
// gravity_map
// ---------------------------------------------------------------------------------------

pub struct GravityMap;

const MAP_KEYS: &[&str] = &["grid", "phi0_deg", "phi1_deg", "phi4_deg", "spread_deg"];

impl JobKind for GravityMap {
    fn name(&self) -> &'static str {
        "gravity_map"
    }

    fn description(&self) -> &'static str {
        "the PARAGRIP arm's sag under its own weight on a joint grid of the workspace (thesis \
         5.5, Figure 5-24): statistics and every pose's TCP position and sag in mm (the \
         result of `paracal stiffness gravity-map --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "grid",
                "values per joint, 1 to 101; default 11 (23 gives 10,327 poses)",
            ),
            ("phi0_deg", "[min, max] of phi0; default [-50, 50]"),
            ("phi1_deg", "[min, max] of phi1; default [60, 150]"),
            ("phi4_deg", "[min, max] of phi4; default [-20, 45]"),
            ("spread_deg", "[min, max] of phi1 - phi4; default [40, 140]"),
        ]
    }

    fn prepare(&self, params: Map<String, Value>, _: &CampaignInfo) -> Result<Value, String> {
        reject_unknown(&params, MAP_KEYS)?;
        let d = GravityMapRequest::default();
        let req = GravityMapRequest {
            grid: get(&params, "grid")?.unwrap_or(d.grid),
            workspace: WorkspaceDeg {
                phi0_deg: get(&params, "phi0_deg")?.unwrap_or(d.workspace.phi0_deg),
                phi1_deg: get(&params, "phi1_deg")?.unwrap_or(d.workspace.phi1_deg),
                phi4_deg: get(&params, "phi4_deg")?.unwrap_or(d.workspace.phi4_deg),
                spread_deg: get(&params, "spread_deg")?.unwrap_or(d.workspace.spread_deg),
            },
        };
        req.validate()?;
        serde_json::to_value(req).map_err(|e| e.to_string())
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let req: GravityMapRequest = stored(params)?;
        run_study(
            ctx,
            "computing the gravity sag map",
            "gravity map: pose",
            |threads, p| gravity_map(&ArmStiffness::default(), &req, threads, p),
        )
    }
}

// ---------------------------------------------------------------------------------------
// influence
// ---------------------------------------------------------------------------------------

pub struct Influence;

impl JobKind for Influence {
    fn name(&self) -> &'static str {
        "influence"
    }

    fn description(&self) -> &'static str {
        "each component's and group's share of the displacement (thesis 5.4.3, eq. 5.57, \
         Figure 5-23) for the single arm and the handling system of three arms holding an \
         object (the result of `paracal stiffness influence --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "samples",
                "random poses and loads per variant, 1 to 10000; default 100",
            ),
            ("force_n", "magnitude of the random force, N; default 50"),
            ("seed", "seed of the random poses and loads; default 1"),
        ]
    }

    fn prepare(&self, params: Map<String, Value>, _: &CampaignInfo) -> Result<Value, String> {
        reject_unknown(&params, &["samples", "force_n", "seed"])?;
        let d = InfluenceRequest::default();
        let req = InfluenceRequest {
            samples: get(&params, "samples")?.unwrap_or(d.samples),
            force_n: get(&params, "force_n")?.unwrap_or(d.force_n),
            seed: get(&params, "seed")?.unwrap_or(d.seed),
        };
        req.validate()?;
        serde_json::to_value(req).map_err(|e| e.to_string())
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let req: InfluenceRequest = stored(params)?;
        run_study(
            ctx,
            "influence analysis",
            "influence analysis: sample",
            |threads, p| influence_report(&ArmStiffness::default(), &req, threads, p),
        )
    }
}

// ---------------------------------------------------------------------------------------
// loadcases
// ---------------------------------------------------------------------------------------

pub struct LoadCases;

impl JobKind for LoadCases {
    fn name(&self) -> &'static str {
        "loadcases"
    }

    fn description(&self) -> &'static str {
        "the identification load cases of thesis Table 9-5 / 9-6: measured, the thesis' \
         model and this model, with the residual of eq. 5.56 (the result of `paracal \
         stiffness loadcases --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "verification",
                "true: the 24 verification cases of Table 9-7 instead (`--verification`)",
            ),
            (
                "measured",
                "with verification: the lab's measurements of the cases as CSV text (`case, \
                 dx_mm, dy_mm, dz_mm`), compared by the statistics of Table 5-2 (`--measured`)",
            ),
        ]
    }

    fn prepare(&self, params: Map<String, Value>, _: &CampaignInfo) -> Result<Value, String> {
        reject_unknown(&params, &["verification", "measured"])?;
        let verification = match params.get("verification") {
            None | Some(Value::Null) => false,
            Some(Value::Bool(b)) => *b,
            Some(other) => {
                return Err(format!("verification: expected true or false, got {other}"))
            }
        };
        let mut out = Map::new();
        out.insert("verification".into(), Value::Bool(verification));
        match params.get("measured") {
            None | Some(Value::Null) => {}
            Some(Value::String(text)) if verification => {
                // Checked now, so a bad file is refused at submission with its lines.
                kinematics::stiffness::verification::parse_measured(text).map_err(|errors| {
                    let shown: Vec<String> =
                        errors.iter().take(10).map(|e| e.to_string()).collect();
                    format!("measured: {}", shown.join("; "))
                })?;
                out.insert("measured".into(), Value::String(text.clone()));
            }
            Some(Value::String(_)) => {
                return Err("measured: the measurements go with verification: true".into())
            }
            Some(other) => {
                return Err(format!(
                    "measured: expected the CSV text of the measurements, got {other}"
                ))
            }
        }
        Ok(Value::Object(out))
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        if params["verification"].as_bool().unwrap_or(false) {
            ctx.progress
                .step(0.1, "solving the 24 verification cases")?;
            let mut report =
                kinematics::stiffness::studies::verification_report(&ArmStiffness::default())
                    .map_err(|e| JobError::Failed(e.to_string()))?;
            if let Some(text) = params["measured"].as_str() {
                use kinematics::stiffness::verification::{add_measured, parse_measured};
                let measured = parse_measured(text)
                    .map_err(|e| JobError::Failed(format!("measured: {} error(s)", e.len())))?;
                add_measured(&mut report, &measured)
                    .map_err(|e| JobError::Failed(format!("measured: {e}")))?;
            }
            ctx.progress.step(0.95, "storing the result")?;
            return to_raw(&report);
        }
        ctx.progress.step(0.1, "solving the eight load cases")?;
        let report = load_cases_report(&ArmStiffness::default())
            .map_err(|e| JobError::Failed(e.to_string()))?;
        ctx.progress.step(0.95, "storing the result")?;
        to_raw(&report)
    }
}

// ---------------------------------------------------------------------------------------
// stiffness_identify
// ---------------------------------------------------------------------------------------

pub struct StiffnessIdentify;

impl JobKind for StiffnessIdentify {
    fn name(&self) -> &'static str {
        "stiffness_identify"
    }

    fn description(&self) -> &'static str {
        "stiffness values of the PARAGRIP arm identified from load tests (thesis 5.4.1, \
         Nelder-Mead on R of eq. 5.56): the values before and after, each test's measured and \
         modelled displacement (the result of `paracal stiffness identify --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "values",
                "values to identify: drive1, drive4, d0_tilt, d0_main, link5, \
                 gripper_tension, gripper_parallel, gripper_perpendicular; default the first \
                 five",
            ),
            (
                "cases",
                "load tests, a list of {joints_deg, without_link3, d0_fixed, at, force_n, axis, \
                 measured_mm}; default the eight of Table 9-6",
            ),
            (
                "iterations",
                "Nelder-Mead iterations at most, 1 to 100000; default 300",
            ),
            (
                "cross_validate",
                "true: also predict each test from the values identified on all the other \
                 tests (leave one out); default false",
            ),
        ]
    }

    fn prepare(&self, params: Map<String, Value>, _: &CampaignInfo) -> Result<Value, String> {
        reject_unknown(
            &params,
            &["values", "cases", "iterations", "cross_validate"],
        )?;
        let d = StiffnessIdentifyRequest::default();
        let req = StiffnessIdentifyRequest {
            values: get(&params, "values")?.unwrap_or(d.values),
            cases: get(&params, "cases")?.or(d.cases),
            iterations: get(&params, "iterations")?.unwrap_or(d.iterations),
            cross_validate: get(&params, "cross_validate")?.unwrap_or(d.cross_validate),
        };
        req.validate()?;
        serde_json::to_value(req).map_err(|e| e.to_string())
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let req: StiffnessIdentifyRequest = stored(params)?;
        ctx.progress.step(
            0.05,
            if req.cross_validate {
                "identifying the stiffness values, then again without each test"
            } else {
                "identifying the stiffness values"
            },
        )?;
        let cancel = ctx.progress.cancel_flag();
        let threads = crate::parallel::Threads::default().with_cancel(cancel.clone());
        let tell = |done: usize, total: usize| {
            let f = 0.1 + 0.85 * done as f64 / total.max(1) as f64;
            // A cancel seen here is the runner's too: no further fold starts.
            let _ = ctx
                .progress
                .step(f, format!("leave-one-out fits: {done} of {total}"));
        };
        let report =
            identify_report(&ArmStiffness::default(), &req, &threads, &tell).map_err(|e| {
                if cancel.load(Ordering::SeqCst) {
                    JobError::Cancelled
                } else {
                    JobError::Failed(e)
                }
            })?;
        ctx.progress.step(0.95, "storing the result")?;
        to_raw(&report)
    }
}
