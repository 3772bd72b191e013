//! Burst reduction: every reading of the CMM is a 1 s burst at 50 Hz whose mean is the
//! measured position (thesis 4.3: "the position is calculated as mean value of the captured
//! data to reduce the influence of measurement noise"). The raw file is a campaign table
//! (`shared/spec/DATA.md`) with one row per sample and a `sample` index (or a per-reading
//! `t_s`); the result is a campaign, one row per (arm, pose, cycle), ready to upload.
//!
//! Each raw row is checked by the campaign reader itself, so a raw file obeys exactly the
//! rules of a campaign (and its errors read the same). Outliers are flagged per burst by a
//! robust rule: a sample is an outlier when on some axis it lies more than `mad_k` scaled
//! median absolute deviations from the burst's median (the modified z-score of Iglewicz and
//! Hoaglin, 3.5); the mean and standard deviation are then taken over the other samples.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::register::RigidTransform;
use super::table::{read_table, Errors};
use super::{mean_std, median, round, MeasureError};
use crate::campaign::{parse_campaign, Campaign, CsvError, JointLayout, Measurement};

/// Columns the reduction adds to the campaign it writes (kept as metadata by the campaign
/// format, so an upload keeps the per-pose spread).
pub const STD_COLUMNS: [&str; 3] = ["x_std_mm", "y_std_mm", "z_std_mm"];
pub const SAMPLES_COLUMN: &str = "samples";
pub const OUTLIERS_COLUMN: &str = "outliers";
/// The per-reading index column of a raw file.
pub const SAMPLE_COLUMN: &str = "sample";

/// MAD of a normal distribution times this is its standard deviation.
const MAD_TO_SIGMA: f64 = 1.4826;
/// At most this many warnings are listed (a file with a systematic issue would repeat one
/// warning per pose).
const MAX_WARNINGS: usize = 50;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReduceOptions {
    /// Modified z-score above which a sample is an outlier (Iglewicz-Hoaglin: 3.5).
    pub mad_k: f64,
    /// Floor of the robust scale: a CMM reports to a finite resolution, so a burst can have
    /// a MAD of zero on an axis, and every sample one digit off would be an "outlier".
    pub min_scale_mm: f64,
    /// Fewest samples per burst for outlier flagging and for a standard deviation.
    pub min_samples: usize,
    /// Encoder readings that vary more than this within a burst mean the arm moved.
    pub max_joint_spread_deg: f64,
    /// Applied to every sample first (camera -> robot frame, from `register`).
    pub transform: Option<RigidTransform>,
}

impl Default for ReduceOptions {
    fn default() -> Self {
        ReduceOptions {
            mad_k: 3.5,
            min_scale_mm: 0.001,
            min_samples: 3,
            max_joint_spread_deg: 0.01,
            transform: None,
        }
    }
}

/// One raw sample: a campaign row plus its index in the burst.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RawSample {
    pub row: Measurement,
    pub sample: Option<u64>,
}

/// A raw burst file as read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RawBursts {
    pub layout: JointLayout,
    pub columns: Vec<String>,
    pub extra_columns: Vec<String>,
    pub samples: Vec<RawSample>,
}

/// One reduced burst.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BurstSummary {
    pub arm: String,
    pub pose: String,
    pub cycle: u32,
    /// First and last line of the burst in the raw file.
    pub lines: [usize; 2],
    /// Samples used for the mean (outliers excluded).
    pub samples: usize,
    /// Lines of the samples flagged as outliers.
    pub outlier_lines: Vec<usize>,
    pub mean_mm: [f64; 3],
    /// Sample standard deviation per axis of the samples used.
    pub std_mm: [f64; 3],
}

/// `paracal measure reduce` result (the campaign itself is in [`Reduced::campaign`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReduceReport {
    pub poses: Vec<BurstSummary>,
    pub samples: usize,
    pub outliers: usize,
    /// sqrt(mean std^2) per axis over the bursts (compare thesis Table 4-3: 0.014, 0.002,
    /// 0.004 mm for a static LED).
    pub pooled_std_mm: [f64; 3],
    pub warnings: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reduced {
    pub campaign: Campaign,
    pub report: ReduceReport,
}

/// The JSON of `paracal measure reduce --json` and of the server's `reduce` job: the
/// summary with the campaign CSV (ready to upload) in `campaign_csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReduceOutput {
    #[serde(flatten)]
    pub report: ReduceReport,
    pub campaign_csv: String,
}

impl Reduced {
    /// The summary with the campaign written as CSV.
    pub fn output(&self) -> ReduceOutput {
        ReduceOutput {
            report: self.report.clone(),
            campaign_csv: crate::campaign::write_campaign(&self.campaign),
        }
    }
}

/// One record written back as CSV text, for the campaign reader.
fn record_text(fields: &[String]) -> String {
    let mut out = String::new();
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        if f.contains([',', '"', '\n', '\r']) {
            out.push('"');
            out.push_str(&f.replace('"', "\"\""));
            out.push('"');
        } else {
            out.push_str(f);
        }
    }
    out.push('\n');
    out
}

/// Reads a raw burst file: the campaign columns plus `sample` (index of the reading in its
/// burst) or a per-reading `t_s`; no two readings of one burst with the same index.
pub fn parse_bursts(text: &str) -> Result<RawBursts, Vec<CsvError>> {
    let mut errors = Errors::default();
    let Some(table) = read_table(text, &mut errors) else {
        return Err(errors.finish());
    };
    let sample_col = table.col(SAMPLE_COLUMN);
    let t_col = table.col("t_s");
    if sample_col.is_none() && t_col.is_none() {
        errors.push(
            table.header_line,
            Some(SAMPLE_COLUMN),
            "missing column: each reading needs its index in the burst (sample) or its time (t_s)",
        );
    }
    for name in STD_COLUMNS.iter().chain(&[SAMPLES_COLUMN, OUTLIERS_COLUMN]) {
        if table.col(name).is_some() {
            errors.push(
                table.header_line,
                Some(name),
                "this column is written by the reduction; rename it in the raw file",
            );
        }
    }
    let header = record_text(&table.names);
    let mut shape: Option<Campaign> = None;
    let mut samples = Vec::new();
    let mut seen: HashMap<(String, String, u32, u64), usize> = HashMap::new();
    for (k, record) in table.rows.iter().enumerate() {
        if errors.is_full() {
            break;
        }
        let one = format!("{header}{}", record_text(&record.cells));
        match parse_campaign(&one) {
            Ok(c) => {
                let Some(mut row) = c.rows.first().cloned() else {
                    continue;
                };
                row.line = record.line;
                let mut cells = table.cells(record, &mut errors);
                let sample = cells.index(sample_col);
                if !cells.ok {
                    continue;
                }
                // Without `sample`, the reading's time identifies it.
                let id = sample.or_else(|| row.t_s.map(f64::to_bits));
                if let Some(id) = id {
                    let key = (row.arm.clone(), row.pose.clone(), row.cycle, id);
                    if let Some(first) = seen.get(&key) {
                        let col = if sample.is_some() {
                            SAMPLE_COLUMN
                        } else {
                            "t_s"
                        };
                        errors.push(
                            record.line,
                            Some(col),
                            format!(
                                "arm {:?}, pose {:?}, cycle {}: this reading is already on line \
                                 {first}",
                                row.arm, row.pose, row.cycle
                            ),
                        );
                        continue;
                    }
                    seen.insert(key, record.line);
                }
                if shape.is_none() {
                    shape = Some(c);
                }
                samples.push(RawSample { row, sample });
            }
            Err(list) => {
                let header_errors: Vec<&CsvError> = list.iter().filter(|e| e.line == 1).collect();
                if !header_errors.is_empty() {
                    // The header is the same for every row (so its problems show on the
                    // first): report them once, against the header line.
                    if k == 0 {
                        for e in header_errors {
                            errors.push(table.header_line, e.column.as_deref(), &e.message);
                        }
                    }
                    break;
                }
                for e in list.iter().filter(|e| e.line != 1) {
                    errors.push(record.line, e.column.as_deref(), &e.message);
                }
            }
        }
    }
    match shape {
        Some(c) if errors.is_empty() => Ok(RawBursts {
            layout: c.layout,
            columns: c.columns,
            extra_columns: c.extra_columns,
            samples,
        }),
        _ => {
            if errors.is_empty() {
                errors.push(table.header_line, None, "no data rows");
            }
            Err(errors.finish())
        }
    }
}

/// Reads, checks and reduces a raw burst file.
pub fn reduce_csv(text: &str, opts: &ReduceOptions) -> Result<Reduced, MeasureError> {
    let raw = parse_bursts(text)?;
    reduce(&raw, opts)
}

fn mean_of(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Option<Vec<f64>> = values.collect();
    let v = v?;
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The warnings of a reduction, at most [`MAX_WARNINGS`] (then one line saying so).
#[derive(Default)]
struct Warnings(Vec<String>);

impl Warnings {
    fn push(&mut self, w: String) {
        if self.0.len() < MAX_WARNINGS {
            self.0.push(w);
        } else if self.0.len() == MAX_WARNINGS {
            self.0.push("more warnings left out".into());
        }
    }
}

/// One burst: the samples of one (arm, pose, cycle) in file order.
type Burst<'r> = ((String, String, u32), Vec<&'r RawSample>);

/// The bursts of a raw file in order of first appearance.
fn bursts(raw: &RawBursts) -> Vec<Burst<'_>> {
    let mut order: Vec<(String, String, u32)> = Vec::new();
    let mut groups: HashMap<(String, String, u32), Vec<&RawSample>> = HashMap::new();
    for s in &raw.samples {
        let key = (s.row.arm.clone(), s.row.pose.clone(), s.row.cycle);
        let group = groups.entry(key.clone()).or_default();
        if group.is_empty() {
            order.push(key);
        }
        group.push(s);
    }
    order
        .into_iter()
        .map(|key| {
            let group = groups.remove(&key).unwrap_or_default();
            (key, group)
        })
        .collect()
}

/// One burst is one static pose: its role and backlash directions cannot change.
fn check_static(group: &[&RawSample], errors: &mut Vec<CsvError>) {
    let first = &group[0].row;
    for s in group.iter().skip(1) {
        if s.row.role != first.role {
            errors.push(CsvError {
                line: s.row.line,
                column: Some("role".into()),
                message: format!("role differs from line {} of the same burst", first.line),
            });
        }
        if s.row.dir != first.dir {
            errors.push(CsvError {
                line: s.row.line,
                column: None,
                message: format!(
                    "backlash direction differs from line {} of the same burst",
                    first.line
                ),
            });
        }
    }
}

/// Robust flagging: a sample is an outlier when on some axis its distance from the median
/// exceeds `mad_k` scaled MADs (with at least `min_samples`, and never fewer than 3).
fn outliers(positions: &[[f64; 3]], opts: &ReduceOptions) -> Vec<bool> {
    let n = positions.len();
    let mut outlier = vec![false; n];
    if n >= opts.min_samples.max(3) {
        for axis in 0..3 {
            let v: Vec<f64> = positions.iter().map(|p| p[axis]).collect();
            let med = median(&v);
            let dev: Vec<f64> = v.iter().map(|x| (x - med).abs()).collect();
            let scale = (MAD_TO_SIGMA * median(&dev)).max(opts.min_scale_mm);
            for (i, d) in dev.iter().enumerate() {
                if d / scale > opts.mad_k {
                    outlier[i] = true;
                }
            }
        }
    }
    outlier
}

/// The mean encoder reading of each joint over the samples kept, with a warning for a joint
/// that moved within the burst.
fn burst_joints(
    raw: &RawBursts,
    group: &[&RawSample],
    kept: &[usize],
    label: &str,
    opts: &ReduceOptions,
    warnings: &mut Warnings,
) -> Vec<f64> {
    (0..group[0].row.joints_deg.len())
        .map(|j| {
            let v: Vec<f64> = kept.iter().map(|&i| group[i].row.joints_deg[j]).collect();
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if hi - lo > opts.max_joint_spread_deg {
                let names = joint_names(&raw.layout);
                warnings.push(format!(
                    "{label}: {} varies by {:.4} deg within the burst; the arm was not at rest",
                    names.get(j).map_or("a joint", String::as_str),
                    hi - lo
                ));
            }
            round(v.iter().sum::<f64>() / v.len().max(1) as f64, 7)
        })
        .collect()
}

/// What one burst reduces to: its campaign row, its summary, and its squared standard
/// deviations for the pooled figure (when two or more samples were kept).
struct ReducedBurst {
    row: Measurement,
    summary: BurstSummary,
    variance: Option<[f64; 3]>,
}

/// The mean (and spread) of one burst over the samples that are not outliers.
fn reduce_burst(
    raw: &RawBursts,
    (key, group): &Burst,
    kept_extras: &[usize],
    opts: &ReduceOptions,
    warnings: &mut Warnings,
) -> ReducedBurst {
    let first = &group[0].row;
    let last_line = group[group.len() - 1].row.line;
    let label = format!(
        "arm {:?}, pose {:?}, cycle {} (lines {}-{last_line})",
        key.0, key.1, key.2, first.line
    );
    let positions: Vec<[f64; 3]> = group
        .iter()
        .map(|s| match &opts.transform {
            Some(t) => t.apply(s.row.position_mm),
            None => s.row.position_mm,
        })
        .collect();
    let n = positions.len();
    let outlier = outliers(&positions, opts);
    let kept: Vec<usize> = (0..n).filter(|&i| !outlier[i]).collect();
    let outlier_lines: Vec<usize> = (0..n)
        .filter(|&i| outlier[i])
        .map(|i| group[i].row.line)
        .collect();
    if outlier_lines.len() * 5 > n {
        warnings.push(format!(
            "{label}: {} of {n} samples are outliers; the LED was probably hidden or the arm \
             moved",
            outlier_lines.len()
        ));
    }
    if kept.len() < opts.min_samples {
        warnings.push(format!(
            "{label}: only {} sample(s) used; the mean is not averaged over a burst",
            kept.len()
        ));
    }
    let mut mean = [0.0; 3];
    let mut std = [0.0; 3];
    for axis in 0..3 {
        let v: Vec<f64> = kept.iter().map(|&i| positions[i][axis]).collect();
        (mean[axis], std[axis]) = mean_std(&v);
    }
    let joints_deg = burst_joints(raw, group, &kept, &label, opts, warnings);
    let used = || kept.iter().map(|&i| &group[i].row);
    let orientation_deg = if used().all(|r| r.orientation_deg.is_some()) {
        let o: Vec<[f64; 3]> = used().filter_map(|r| r.orientation_deg).collect();
        (!o.is_empty()).then(|| {
            [0, 1, 2].map(|a| round(o.iter().map(|v| v[a]).sum::<f64>() / o.len() as f64, 7))
        })
    } else {
        None
    };
    let mut extra: Vec<String> = Vec::new();
    for &c in kept_extras {
        let v = &first.extra[c];
        if group.iter().any(|s| &s.row.extra[c] != v) {
            warnings.push(format!(
                "{label}: column {} differs within the burst; the first value is kept",
                raw.extra_columns[c]
            ));
        }
        extra.push(v.clone());
    }
    extra.extend(std.iter().map(|s| round(*s, 6).to_string()));
    extra.push(kept.len().to_string());
    extra.push(outlier_lines.len().to_string());
    ReducedBurst {
        row: Measurement {
            line: first.line,
            arm: key.0.clone(),
            pose: key.1.clone(),
            cycle: key.2,
            role: first.role,
            joints_deg,
            position_mm: mean.map(|m| round(m, 6)),
            orientation_deg,
            t_s: mean_of(used().map(|r| r.t_s)).map(|t| round(t, 3)),
            payload_kg: mean_of(used().map(|r| r.payload_kg)).map(|v| round(v, 6)),
            dir: first.dir.clone(),
            temp_c: mean_of(used().map(|r| r.temp_c)).map(|v| round(v, 4)),
            setup: first.setup.clone(),
            std_mm: [None; 3],
            extra,
        },
        summary: BurstSummary {
            arm: key.0.clone(),
            pose: key.1.clone(),
            cycle: key.2,
            lines: [first.line, last_line],
            samples: kept.len(),
            outlier_lines,
            mean_mm: mean,
            std_mm: std,
        },
        variance: (kept.len() >= 2).then(|| std.map(|s| s * s)),
    }
}

/// Averages every burst; flags outliers; checks that a burst is one static pose.
pub fn reduce(raw: &RawBursts, opts: &ReduceOptions) -> Result<Reduced, MeasureError> {
    let bursts = bursts(raw);
    let mut errors: Vec<CsvError> = Vec::new();
    for (_, group) in &bursts {
        check_static(group, &mut errors);
    }
    let sample_index = raw.extra_columns.iter().position(|c| c == SAMPLE_COLUMN);
    let kept_extras: Vec<usize> = (0..raw.extra_columns.len())
        .filter(|&i| Some(i) != sample_index)
        .collect();
    let mut warnings = Warnings::default();
    let reduced: Vec<ReducedBurst> = bursts
        .iter()
        .map(|b| reduce_burst(raw, b, &kept_extras, opts, &mut warnings))
        .collect();
    if !errors.is_empty() {
        errors.sort_by_key(|e| e.line);
        return Err(MeasureError::Input { errors });
    }
    let variances: Vec<[f64; 3]> = reduced.iter().filter_map(|r| r.variance).collect();
    let pooled_std_mm = [0, 1, 2].map(|a| {
        if variances.is_empty() {
            0.0
        } else {
            (variances.iter().map(|v| v[a]).sum::<f64>() / variances.len() as f64).sqrt()
        }
    });
    let (rows, poses): (Vec<Measurement>, Vec<BurstSummary>) =
        reduced.into_iter().map(|r| (r.row, r.summary)).unzip();
    let outliers = poses.iter().map(|p| p.outlier_lines.len()).sum();
    let mut extra_columns: Vec<String> = kept_extras
        .iter()
        .map(|&i| raw.extra_columns[i].clone())
        .collect();
    extra_columns.extend(STD_COLUMNS.iter().map(|s| s.to_string()));
    extra_columns.push(SAMPLES_COLUMN.into());
    extra_columns.push(OUTLIERS_COLUMN.into());
    let mut columns: Vec<String> = raw
        .columns
        .iter()
        .filter(|c| c.as_str() != SAMPLE_COLUMN)
        .cloned()
        .collect();
    columns.extend(extra_columns.iter().skip(kept_extras.len()).cloned());
    Ok(Reduced {
        campaign: Campaign {
            layout: raw.layout.clone(),
            columns,
            extra_columns,
            rows,
        },
        report: ReduceReport {
            poses,
            samples: raw.samples.len(),
            outliers,
            pooled_std_mm,
            warnings: warnings.0,
        },
    })
}

fn joint_names(layout: &JointLayout) -> Vec<String> {
    match layout {
        JointLayout::Paragrip => ["phi0_deg", "phi1_deg", "phi4_deg"]
            .map(String::from)
            .to_vec(),
        JointLayout::Serial { joints } => (1..=*joints).map(|k| format!("q{k}_deg")).collect(),
    }
}
