//! What a job kind's `run` is given and gives back: the campaign's files ([`JobContext`]),
//! the progress handle that is also the cancellation point ([`Progress`]), and why a job
//! gave no result ([`JobError`]). The runner makes them; the kinds use them; it imports no
//! resource.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use kinematics::campaign::{parse_campaign, Campaign};
use serde_json::Value;
use tokio::sync::mpsc;

/// Why a job did not give a result.
#[derive(Debug, Clone, PartialEq)]
pub enum JobError {
    Cancelled,
    Failed(String),
}

/// A running job's way to report progress. Each report is also a cancellation point.
pub struct Progress {
    tx: mpsc::UnboundedSender<(f64, String)>,
    cancel: Arc<AtomicBool>,
}

impl Progress {
    /// A handle that sends its reports to `tx` and stops when `cancel` is set.
    pub fn new(tx: mpsc::UnboundedSender<(f64, String)>, cancel: Arc<AtomicBool>) -> Progress {
        Progress { tx, cancel }
    }

    /// The job's cancel flag, for work that checks it between its own units (the
    /// diagnosis' candidate fits).
    pub fn cancel_flag(&self) -> Arc<AtomicBool> {
        self.cancel.clone()
    }

    /// Reports `fraction` (0 to 1) done with a message, or stops the job if it was cancelled.
    pub fn step(&self, fraction: f64, message: impl Into<String>) -> Result<(), JobError> {
        if self.cancel.load(Ordering::SeqCst) {
            return Err(JobError::Cancelled);
        }
        let f = if fraction.is_finite() {
            fraction.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let _ = self.tx.send((f, message.into()));
        Ok(())
    }
}

/// What a kind's `run` gets: its campaign's files and the progress handle.
pub struct JobContext {
    pub job_id: i64,
    pub campaign_id: i64,
    pub campaign_name: String,
    /// (measurement set id, raw file) of the sets the job was given, in upload order.
    pub sets: Vec<(i64, String)>,
    /// (raw file id, text) of the raw files the job was given (`JobKind::raw_inputs`).
    pub raw_files: Vec<(i64, String)>,
    /// (kind, stored parameters, result) of the job named by `JobKind::calibration_job`.
    pub calibration: Option<(String, Value, String)>,
    /// (name, measurement sets) of the campaign named by `JobKind::validation_campaign`.
    pub validation: Option<(String, Vec<(i64, String)>)>,
    pub progress: Progress,
}

impl JobContext {
    /// The job's measurement files read back into one campaign (None when there are none).
    /// The stored raw files are read with the same reader as at upload, so the job sees
    /// exactly what the command line would see in those files.
    pub fn campaign(&self) -> Result<Option<Campaign>, JobError> {
        read_sets(&self.sets)
    }

    /// The validation campaign's measurement files as one campaign, with its name.
    pub fn validation_campaign(&self) -> Result<Option<(String, Campaign)>, JobError> {
        let Some((name, sets)) = &self.validation else {
            return Ok(None);
        };
        match read_sets(sets)? {
            Some(c) => Ok(Some((name.clone(), c))),
            None => Err(JobError::Failed(format!(
                "validate: campaign {name} has no measurements"
            ))),
        }
    }

    /// The job's self-calibration tables (id, raw file), in upload order.
    pub fn selfcal_sets(&self) -> Vec<(i64, &str)> {
        self.sets
            .iter()
            .filter(|(_, text)| super::store::is_selfcal_table(text))
            .map(|(id, text)| (*id, text.as_str()))
            .collect()
    }
}

/// Measurement files read back into one campaign (None when there are none). The stored
/// raw files are read with the same reader as at upload, so the job sees exactly what the
/// command line would see in those files.
fn read_sets(sets: &[(i64, String)]) -> Result<Option<Campaign>, JobError> {
    let mut merged: Option<Campaign> = None;
    // Self-calibration tables are read by their own job kind.
    let arm_sets = sets
        .iter()
        .filter(|(_, text)| !super::store::is_selfcal_table(text));
    for (id, text) in arm_sets {
        let c = parse_campaign(text).map_err(|e| {
            JobError::Failed(format!(
                "measurement set {id} no longer reads ({} problems, first: {})",
                e.len(),
                e.first().map(|e| e.to_string()).unwrap_or_default()
            ))
        })?;
        match &mut merged {
            None => merged = Some(c),
            Some(m) => m.append(c).map_err(JobError::Failed)?,
        }
    }
    Ok(merged)
}
