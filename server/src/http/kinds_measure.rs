//! The preprocessing job kinds of issue 9 (raw CMM data to TCP positions): `sphere_fit`,
//! `register`, `reduce` and `drift`. Each reads raw files of the campaign (`raw_files.rs`)
//! named by id in its parameters, and its result is exactly the JSON that
//! `paracal measure sphere-fit | register | reduce | drift --json` prints for the same files
//! and options (the same `kinematics::measure` functions build both).
//!
//! A registration is applied by `reduce` and `drift` when the parameters carry it as
//! `transform`: the `register` result itself (or any `{"rotation", "translation_mm"}`), as
//! the command line's `--transform reg.json` reads it.

use kinematics::measure::{
    drift_csv, reduce_csv, register_csv, sphere_fit_csv, DriftOptions, MeasureError, ReduceOptions,
    RigidTransform, SphereFitOptions,
};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;
use serde_json::{Map, Value};

use super::job_context::{JobContext, JobError};
use super::kinds::{only_keys, param, stored, to_raw, CampaignInfo, JobKind};
use super::raw_files::{parse_frame, RawKind};

/// Most points of a drift chart series a job may ask for.
const MAX_DRIFT_POINTS: usize = 100_000;

/// The client's parameters, read field by field so that every error names its field.
struct Params<'a> {
    map: &'a Map<String, Value>,
}

impl Params<'_> {
    fn get<T: DeserializeOwned>(&self, key: &str) -> Result<Option<T>, String> {
        param(self.map, key)
    }

    /// Unknown keys are refused, so a typo (`"fiel"`) is not silently ignored.
    fn only(&self, known: &[&str]) -> Result<(), String> {
        only_keys(self.map, known)
    }

    /// The id of a raw file of the campaign of the `want` kind.
    fn file(&self, key: &str, want: RawKind, campaign: &CampaignInfo) -> Result<i64, String> {
        let Some(id) = self.get::<i64>(key)? else {
            return Err(format!(
                "{key}: missing; the id of a raw file of kind {} (upload it to \
                 /api/campaigns/{}/raw_files?kind={})",
                want.as_str(),
                campaign.id,
                want.as_str()
            ));
        };
        match campaign.raw_files.iter().find(|(f, _)| *f == id) {
            None => Err(format!(
                "{key}: campaign {} has no raw file {id}",
                campaign.id
            )),
            Some((_, kind)) if kind != want.as_str() => Err(format!(
                "{key}: raw file {id} is a {kind} file; this parameter takes a {} file",
                want.as_str()
            )),
            Some(_) => Ok(id),
        }
    }

    /// A registration to apply: `{"rotation", "translation_mm"}` (a `register` result).
    fn transform(&self) -> Result<Option<RigidTransform>, String> {
        self.get("transform")
    }
}

fn to_value<T: Serialize>(v: &T) -> Result<Value, String> {
    serde_json::to_value(v).map_err(|e| e.to_string())
}

/// The text of a raw file the job was given.
fn text(ctx: &JobContext, id: i64) -> Result<&str, JobError> {
    ctx.raw_files
        .iter()
        .find(|(f, _)| *f == id)
        .map(|(_, t)| t.as_str())
        .ok_or_else(|| JobError::Failed(format!("raw file {id} is not among the job's inputs")))
}

/// A file that reads but cannot give an answer fails the job with the reason; input errors
/// cannot happen for a file checked at upload, but are reported the same way if they do.
fn failed(id: i64, e: MeasureError) -> JobError {
    match e {
        MeasureError::Degenerate { message } => {
            JobError::Failed(format!("raw file {id}: {message}"))
        }
        MeasureError::Input { errors } => JobError::Failed(format!(
            "raw file {id} no longer reads ({} problems, first: {})",
            errors.len(),
            errors.first().map(|e| e.to_string()).unwrap_or_default()
        )),
    }
}

fn ids(params: &Value, keys: &[&str]) -> Vec<i64> {
    keys.iter()
        .filter_map(|k| params.get(*k).and_then(Value::as_i64))
        .collect()
}

// ---------------------------------------------------------------------------------------
// sphere_fit
// ---------------------------------------------------------------------------------------

pub struct SphereFit;

#[derive(Debug, Serialize, Deserialize)]
struct SphereFitParams {
    file: i64,
    min_arc_deg: f64,
}

impl JobKind for SphereFit {
    fn name(&self) -> &'static str {
        "sphere_fit"
    }

    fn description(&self) -> &'static str {
        "sphere centre of every adapter LED and their common centre, the TCP, from a raw \
         file of kind leds (the result of `paracal measure sphere-fit --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            ("file", "id of a raw file of kind leds"),
            (
                "min_arc_deg",
                "warn when an LED's path covers less arc, degrees; default 60",
            ),
        ]
    }

    fn prepare(
        &self,
        params: Map<String, Value>,
        campaign: &CampaignInfo,
    ) -> Result<Value, String> {
        let p = Params { map: &params };
        p.only(&["file", "min_arc_deg"])?;
        let file = p.file("file", RawKind::Leds, campaign)?;
        let min_arc_deg: f64 = p.get("min_arc_deg")?.unwrap_or(60.0);
        if !(min_arc_deg.is_finite() && (0.0..=180.0).contains(&min_arc_deg)) {
            return Err("min_arc_deg: between 0 and 180 degrees".into());
        }
        to_value(&SphereFitParams { file, min_arc_deg })
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let p: SphereFitParams = stored(params)?;
        let text = text(ctx, p.file)?;
        ctx.progress.step(
            0.1,
            format!("fitting the LED spheres of raw file {}", p.file),
        )?;
        let opts = SphereFitOptions {
            min_arc_deg: p.min_arc_deg,
            ..Default::default()
        };
        let report = sphere_fit_csv(text, &opts).map_err(|e| failed(p.file, e))?;
        ctx.progress.step(0.95, "storing the result")?;
        to_raw(&report)
    }

    fn reads_measurements(&self) -> bool {
        false
    }

    fn raw_inputs(&self, params: &Value) -> Vec<i64> {
        ids(params, &["file"])
    }
}

// ---------------------------------------------------------------------------------------
// register
// ---------------------------------------------------------------------------------------

pub struct Register;

#[derive(Debug, Serialize, Deserialize)]
struct RegisterParams {
    marks: i64,
    nominal: i64,
}

impl JobKind for Register {
    fn name(&self) -> &'static str {
        "register"
    }

    fn description(&self) -> &'static str {
        "rigid transform camera -> robot frame from the probed reference marks and their \
         nominal frame (the result of `paracal measure register --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "marks",
                "id of a raw file of kind marks (probed, camera frame)",
            ),
            (
                "nominal",
                "id of a raw file of kind frame (nominal frame JSON)",
            ),
        ]
    }

    fn prepare(
        &self,
        params: Map<String, Value>,
        campaign: &CampaignInfo,
    ) -> Result<Value, String> {
        let p = Params { map: &params };
        p.only(&["marks", "nominal"])?;
        let marks = p.file("marks", RawKind::Marks, campaign)?;
        let nominal = p.file("nominal", RawKind::Frame, campaign)?;
        to_value(&RegisterParams { marks, nominal })
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let p: RegisterParams = stored(params)?;
        let frame = parse_frame(text(ctx, p.nominal)?).map_err(|e| {
            JobError::Failed(format!(
                "raw file {} no longer reads (line {}: {})",
                p.nominal,
                e.line.unwrap_or(0),
                e.message
            ))
        })?;
        let marks = text(ctx, p.marks)?;
        ctx.progress.step(
            0.1,
            format!(
                "registering raw file {} on the frame of raw file {}",
                p.marks, p.nominal
            ),
        )?;
        let report = register_csv(marks, &frame).map_err(|e| failed(p.marks, e))?;
        ctx.progress.step(0.95, "storing the result")?;
        to_raw(&report)
    }

    fn reads_measurements(&self) -> bool {
        false
    }

    fn raw_inputs(&self, params: &Value) -> Vec<i64> {
        ids(params, &["marks", "nominal"])
    }
}

// ---------------------------------------------------------------------------------------
// reduce
// ---------------------------------------------------------------------------------------

pub struct Reduce;

#[derive(Debug, Serialize, Deserialize)]
struct ReduceParams {
    file: i64,
    mad_k: f64,
    transform: Option<RigidTransform>,
}

impl JobKind for Reduce {
    fn name(&self) -> &'static str {
        "reduce"
    }

    fn description(&self) -> &'static str {
        "average the 50 Hz bursts of a raw file of kind raw into a campaign CSV ready to \
         upload, with the per-pose std and the flagged outliers (the result of `paracal \
         measure reduce --json`; store the campaign by posting its campaign_csv to \
         /api/campaigns/{id}/measurements)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            ("file", "id of a raw file of kind raw"),
            (
                "mad_k",
                "scaled median absolute deviations above which a sample is an outlier; \
                 default 3.5",
            ),
            (
                "transform",
                "a register result (or {rotation, translation_mm}) applied to every sample",
            ),
        ]
    }

    fn prepare(
        &self,
        params: Map<String, Value>,
        campaign: &CampaignInfo,
    ) -> Result<Value, String> {
        let p = Params { map: &params };
        p.only(&["file", "mad_k", "transform"])?;
        let file = p.file("file", RawKind::Raw, campaign)?;
        let mad_k: f64 = p.get("mad_k")?.unwrap_or(3.5);
        if !(mad_k.is_finite() && mad_k > 0.0) {
            return Err(format!("mad_k: {mad_k}: must be a positive number"));
        }
        let transform = p.transform()?;
        to_value(&ReduceParams {
            file,
            mad_k,
            transform,
        })
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let p: ReduceParams = stored(params)?;
        let text = text(ctx, p.file)?;
        ctx.progress
            .step(0.1, format!("reducing the bursts of raw file {}", p.file))?;
        let opts = ReduceOptions {
            mad_k: p.mad_k,
            transform: p.transform,
            ..Default::default()
        };
        let reduced = reduce_csv(text, &opts).map_err(|e| failed(p.file, e))?;
        ctx.progress.step(0.9, "writing the campaign")?;
        to_raw(&reduced.output())
    }

    fn reads_measurements(&self) -> bool {
        false
    }

    fn raw_inputs(&self, params: &Value) -> Vec<i64> {
        ids(params, &["file"])
    }
}

// ---------------------------------------------------------------------------------------
// drift
// ---------------------------------------------------------------------------------------

pub struct Drift;

#[derive(Debug, Serialize, Deserialize)]
struct DriftParams {
    file: i64,
    points: usize,
    transform: Option<RigidTransform>,
}

impl JobKind for Drift {
    fn name(&self) -> &'static str {
        "drift"
    }

    fn description(&self) -> &'static str {
        "linear drift per axis of the fixed reference LED over a campaign, with a chart \
         series, from a raw file of kind reference (the result of `paracal measure drift \
         --json`)"
    }

    fn parameters(&self) -> &'static [(&'static str, &'static str)] {
        &[
            ("file", "id of a raw file of kind reference"),
            ("points", "most points of the chart series; default 500"),
            (
                "transform",
                "a register result (or {rotation, translation_mm}) applied to every reading",
            ),
        ]
    }

    fn prepare(
        &self,
        params: Map<String, Value>,
        campaign: &CampaignInfo,
    ) -> Result<Value, String> {
        let p = Params { map: &params };
        p.only(&["file", "points", "transform"])?;
        let file = p.file("file", RawKind::Reference, campaign)?;
        let points: usize = p.get("points")?.unwrap_or(500);
        if !(1..=MAX_DRIFT_POINTS).contains(&points) {
            return Err(format!("points: between 1 and {MAX_DRIFT_POINTS}"));
        }
        let transform = p.transform()?;
        to_value(&DriftParams {
            file,
            points,
            transform,
        })
    }

    fn run(&self, params: &Value, ctx: &JobContext) -> Result<Box<RawValue>, JobError> {
        let p: DriftParams = stored(params)?;
        let text = text(ctx, p.file)?;
        ctx.progress.step(
            0.1,
            format!(
                "fitting the drift of the reference LED in raw file {}",
                p.file
            ),
        )?;
        let opts = DriftOptions {
            max_points: p.points,
            transform: p.transform,
        };
        let report = drift_csv(text, &opts).map_err(|e| failed(p.file, e))?;
        ctx.progress.step(0.95, "storing the result")?;
        to_raw(&report)
    }

    fn reads_measurements(&self) -> bool {
        false
    }

    fn raw_inputs(&self, params: &Value) -> Vec<i64> {
        ids(params, &["file"])
    }
}
