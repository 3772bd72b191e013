//! Drift of a fixed reference LED over a campaign (thesis 4.3, Table 4-3: 0.04 mm in 3 h,
//! 0.12 mm in 7 h in x; "not critical for a typical 1-2 hour lasting calibration").
//!
//! The rate per axis is the least-squares slope of position against time, with its standard
//! error; the series for a chart is the deviation from the fitted start position, averaged
//! into at most `max_points` time bins (a 7 h log at 50 Hz has 1.26 million samples).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::register::RigidTransform;
use super::table::{read_table, Errors};
use super::{MeasureError, CAMERA_RANGE_MM};
use crate::campaign::CsvError;

/// One reading of the reference LED.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriftSample {
    pub line: usize,
    pub t_s: f64,
    pub position_mm: [f64; 3],
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriftOptions {
    /// Most points of the chart series.
    pub max_points: usize,
    /// Applied to every sample first (camera -> robot frame, from `register`).
    pub transform: Option<RigidTransform>,
}

impl Default for DriftOptions {
    fn default() -> Self {
        DriftOptions {
            max_points: 500,
            transform: None,
        }
    }
}

/// One point of the chart: mean time and mean deviation of a bin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriftPoint {
    pub t_h: f64,
    pub deviation_mm: [f64; 3],
    pub samples: usize,
}

/// `paracal measure drift` result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriftReport {
    /// Least-squares slope per axis.
    pub rate_mm_per_h: [f64; 3],
    pub rate_std_mm_per_h: [f64; 3],
    /// Peak-to-peak (max - min) of the readings per axis: the thesis' "maximum deviation of
    /// the reference LED position" (Table 4-3).
    pub max_deviation_mm: [f64; 3],
    /// rate * duration: the drift over the whole log (the thesis' "position drift for
    /// measurement 1 (3 h duration)").
    pub drift_mm: [f64; 3],
    /// Standard deviation of the readings about their mean (thesis Table 4-3: 0.014,
    /// 0.002, 0.004 mm over 27 s).
    pub std_mm: [f64; 3],
    /// Standard deviation about the fitted line: the noise without the drift.
    pub residual_std_mm: [f64; 3],
    /// Fitted position at the first reading.
    pub start_mm: [f64; 3],
    /// Time of the first reading, hours (`t_s / 3600`): the fitted deviation of the series
    /// at `t_h` is `rate_mm_per_h * (t_h - start_t_h)`.
    pub start_t_h: f64,
    pub duration_h: f64,
    pub samples: usize,
    pub series: Vec<DriftPoint>,
    pub warnings: Vec<String>,
}

/// Reads `t_s, x_mm, y_mm, z_mm` (other columns ignored: a reduced campaign of the reference
/// LED reads as well).
pub fn parse_drift(text: &str) -> Result<Vec<DriftSample>, Vec<CsvError>> {
    let mut errors = Errors::default();
    let Some(table) = read_table(text, &mut errors) else {
        return Err(errors.finish());
    };
    let t = table.required("t_s", &mut errors);
    let xyz = ["x_mm", "y_mm", "z_mm"].map(|n| table.required(n, &mut errors));
    let mut out = Vec::new();
    for record in &table.rows {
        if errors.is_full() {
            break;
        }
        let mut row = table.cells(record, &mut errors);
        let t_s = row.number(t, true);
        let p = row.point(xyz, CAMERA_RANGE_MM);
        if let (true, Some(t_s), Some(p)) = (row.ok, t_s, p) {
            out.push(DriftSample {
                line: record.line,
                t_s,
                position_mm: p,
            });
        }
    }
    if errors.is_empty() {
        Ok(out)
    } else {
        Err(errors.finish())
    }
}

pub fn drift_csv(text: &str, opts: &DriftOptions) -> Result<DriftReport, MeasureError> {
    let samples = parse_drift(text)?;
    drift(&samples, opts)
}

/// Linear drift per axis.
pub fn drift(samples: &[DriftSample], opts: &DriftOptions) -> Result<DriftReport, MeasureError> {
    let n = samples.len();
    if n < 3 {
        return Err(MeasureError::degenerate(format!(
            "{n} reading(s); a drift needs at least 3"
        )));
    }
    let pos: Vec<Vector3<f64>> = samples
        .iter()
        .map(|s| {
            Vector3::from(match &opts.transform {
                Some(t) => t.apply(s.position_mm),
                None => s.position_mm,
            })
        })
        .collect();
    let t_h: Vec<f64> = samples.iter().map(|s| s.t_s / 3600.0).collect();
    let nf = n as f64;
    let t_mean = t_h.iter().sum::<f64>() / nf;
    let stt: f64 = t_h.iter().map(|t| (t - t_mean).powi(2)).sum();
    let t0 = t_h.iter().copied().fold(f64::INFINITY, f64::min);
    let t1 = t_h.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let duration = t1 - t0;
    // 1 ms over the whole log: the times do not vary.
    if duration.is_nan() || duration <= 1e-3 / 3600.0 || stt.is_nan() || stt <= 0.0 {
        return Err(MeasureError::degenerate(format!(
            "t_s does not vary (lines {}-{}); a drift needs readings over time",
            samples[0].line,
            samples[n - 1].line
        )));
    }
    let mut warnings = Vec::new();
    if samples.windows(2).any(|w| w[1].t_s < w[0].t_s) {
        warnings.push("t_s is not in increasing order (the fit and the series do not need it, but check the log)".into());
    }
    let p_mean = pos.iter().fold(Vector3::zeros(), |a, p| a + p) / nf;
    let mut rate = [0.0; 3];
    let mut rate_std = [0.0; 3];
    let mut std = [0.0; 3];
    let mut res_std = [0.0; 3];
    let mut start = [0.0; 3];
    let mut ptp = [0.0; 3];
    for a in 0..3 {
        let stp: f64 = t_h
            .iter()
            .zip(&pos)
            .map(|(t, p)| (t - t_mean) * (p[a] - p_mean[a]))
            .sum();
        let b = stp / stt;
        let intercept = p_mean[a] - b * t_mean;
        let ssr: f64 = t_h
            .iter()
            .zip(&pos)
            .map(|(t, p)| (p[a] - intercept - b * t).powi(2))
            .sum();
        let sst: f64 = pos.iter().map(|p| (p[a] - p_mean[a]).powi(2)).sum();
        let s2 = ssr / (nf - 2.0);
        rate[a] = b;
        rate_std[a] = (s2 / stt).sqrt();
        res_std[a] = s2.sqrt();
        std[a] = (sst / (nf - 1.0)).sqrt();
        start[a] = intercept + b * t0;
        let lo = pos.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min);
        let hi = pos.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max);
        ptp[a] = hi - lo;
    }

    // Chart series: equal time bins, each the mean of its readings.
    let bins = opts.max_points.max(1);
    let mut acc: Vec<(f64, Vector3<f64>, usize)> = vec![(0.0, Vector3::zeros(), 0); bins];
    for (t, p) in t_h.iter().zip(&pos) {
        let k = (((t - t0) / duration) * bins as f64) as usize;
        let k = k.min(bins - 1);
        acc[k].0 += t;
        acc[k].1 += p;
        acc[k].2 += 1;
    }
    let start_v = Vector3::from(start);
    let series = acc
        .into_iter()
        .filter(|(_, _, c)| *c > 0)
        .map(|(t, p, c)| {
            let d = p / c as f64 - start_v;
            DriftPoint {
                t_h: t / c as f64,
                deviation_mm: [d.x, d.y, d.z],
                samples: c,
            }
        })
        .collect();
    Ok(DriftReport {
        rate_mm_per_h: rate,
        rate_std_mm_per_h: rate_std,
        max_deviation_mm: ptp,
        drift_mm: rate.map(|r| r * duration),
        std_mm: std,
        residual_std_mm: res_std,
        start_mm: start,
        start_t_h: t0,
        duration_h: duration,
        samples: n,
        series,
        warnings,
    })
}
