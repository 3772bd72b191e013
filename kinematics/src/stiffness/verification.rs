//! A lab's own measurements of the verification cases of Table 9-7 against the model, with
//! the statistics of thesis Table 5-2 (section 5.4.2).
//!
//! The measurements are a CSV file: `case` (1..24, the numbering of
//! [`super::studies::verification_report`]: position 1 under x, y, z, then position 2, ...)
//! and `dx_mm, dy_mm, dz_mm`, the TCP displacement measured under that case's load in the arm
//! base frame. Other columns are ignored. The thesis left out its measurements 1 and 5 under
//! the x load (cases 1 and 13 here) as measurement errors; a lab leaves out the rows it does
//! not trust, and the statistics are over the rows given.
//!
//! Table 5-2 gives, over the cases kept, the minimum, mean and maximum of the deviation
//! between modelled and measured displacement per axis (|dx|, |dy|, |dz|) and of its norm
//! |dr|. The thesis found a mean norm of 0.13 mm and a maximum of 0.22 mm, "a 10 % deviation
//! from the average measurement value".

use serde::{Deserialize, Serialize};

use super::studies::VerificationReport;
use crate::campaign::{CsvError, Errors};
use crate::measure::table::read_table;

/// Measured displacements beyond this are a unit mistake (the modelled ones are about 1 mm).
const LIMIT_MM: f64 = 50.0;

/// One measured case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasuredCase {
    pub line: usize,
    pub case: u32,
    pub displacement_mm: [f64; 3],
}

/// Reads the measurements; every problem with its line and column.
pub fn parse_measured(text: &str) -> Result<Vec<MeasuredCase>, Vec<CsvError>> {
    let mut errors = Errors::default();
    let Some(table) = read_table(text, &mut errors) else {
        return Err(errors.finish());
    };
    let case_col = table.required("case", &mut errors);
    let cols = ["dx_mm", "dy_mm", "dz_mm"].map(|n| table.required(n, &mut errors));
    let mut out: Vec<MeasuredCase> = Vec::new();
    for record in &table.rows {
        if errors.is_full() {
            break;
        }
        let mut row = table.cells(record, &mut errors);
        let case = row.index(case_col);
        let d = row.point(cols, LIMIT_MM);
        let (true, Some(case), Some(d)) = (row.ok, case, d) else {
            continue;
        };
        if !(1..=24).contains(&case) {
            errors.push(
                record.line,
                Some("case"),
                format!("case {case}: the verification cases are 1 to 24"),
            );
            continue;
        }
        if let Some(first) = out.iter().find(|m| u64::from(m.case) == case) {
            errors.push(
                record.line,
                Some("case"),
                format!("case {case} is already on line {}", first.line),
            );
            continue;
        }
        out.push(MeasuredCase {
            line: record.line,
            case: case as u32,
            displacement_mm: d,
        });
    }
    if errors.is_empty() {
        Ok(out)
    } else {
        Err(errors.finish())
    }
}

/// Minimum, mean and maximum of |dx|, |dy|, |dz| and |dr| (mm), as the rows of Table 5-2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeviationStats {
    pub min_mm: [f64; 4],
    pub mean_mm: [f64; 4],
    pub max_mm: [f64; 4],
}

/// Table 5-2 of the thesis (its 19 cases without measurements 1 and 5 under the x load).
pub const THESIS_TABLE_5_2: DeviationStats = DeviationStats {
    min_mm: [0.01, 0.00, 0.01, 0.04],
    mean_mm: [0.07, 0.04, 0.09, 0.13],
    max_mm: [0.14, 0.15, 0.21, 0.22],
};

/// One case, modelled against measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseDeviation {
    pub case: u32,
    pub position: u32,
    pub axis: String,
    pub modelled_mm: [f64; 3],
    pub measured_mm: [f64; 3],
    /// Measured minus modelled.
    pub deviation_mm: [f64; 3],
    pub deviation_norm_mm: f64,
}

/// The comparison added to a [`VerificationReport`] by `--measured`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasuredComparison {
    pub cases: Vec<CaseDeviation>,
    pub stats: DeviationStats,
    /// The mean norm of the measured displacements, and the mean deviation norm as a share
    /// of it (the thesis: 10 %).
    pub mean_measured_mm: f64,
    pub mean_deviation_share: f64,
    /// Thesis Table 5-2, to compare with.
    pub thesis: DeviationStats,
}

/// Adds a lab's measurements to `report`: each measured case's `measured_mm` and
/// `deviation_mm`, and the comparison with Table 5-2's statistics as `measured`. Nothing is
/// changed when a measurement does not fit the report.
pub fn add_measured(
    report: &mut VerificationReport,
    measured: &[MeasuredCase],
) -> Result<(), String> {
    let m = compare(report, measured)?;
    for d in &m.cases {
        if let Some(c) = report.cases.iter_mut().find(|c| c.case == d.case) {
            c.measured_mm = Some(d.measured_mm);
            c.deviation_mm = Some(d.deviation_mm);
        }
    }
    report.measured = Some(m);
    Ok(())
}

/// Compares the measurements with the modelled cases of `report` (Table 5-2's statistics).
pub fn compare(
    report: &VerificationReport,
    measured: &[MeasuredCase],
) -> Result<MeasuredComparison, String> {
    if measured.is_empty() {
        return Err("the file has no measured case".into());
    }
    let mut cases = Vec::new();
    for m in measured {
        let c = report
            .cases
            .iter()
            .find(|c| c.case == m.case)
            .ok_or_else(|| {
                format!(
                    "line {}: case {} is not a verification case",
                    m.line, m.case
                )
            })?;
        let d: [f64; 3] = std::array::from_fn(|i| m.displacement_mm[i] - c.modelled_mm[i]);
        cases.push(CaseDeviation {
            case: m.case,
            position: c.position,
            axis: c.axis.clone(),
            modelled_mm: c.modelled_mm,
            measured_mm: m.displacement_mm,
            deviation_mm: d,
            deviation_norm_mm: d[0].hypot(d[1]).hypot(d[2]),
        });
    }
    cases.sort_by_key(|c| c.case);
    let column = |k: usize| -> Vec<f64> {
        cases
            .iter()
            .map(|c| {
                if k < 3 {
                    c.deviation_mm[k].abs()
                } else {
                    c.deviation_norm_mm
                }
            })
            .collect()
    };
    let n = cases.len() as f64;
    let stats = DeviationStats {
        min_mm: std::array::from_fn(|k| column(k).into_iter().fold(f64::INFINITY, f64::min)),
        mean_mm: std::array::from_fn(|k| column(k).iter().sum::<f64>() / n),
        max_mm: std::array::from_fn(|k| column(k).into_iter().fold(0.0, f64::max)),
    };
    let mean_measured_mm = measured
        .iter()
        .map(|m| {
            let d = m.displacement_mm;
            d[0].hypot(d[1]).hypot(d[2])
        })
        .sum::<f64>()
        / n;
    let mean_deviation_share = if mean_measured_mm > 0.0 {
        stats.mean_mm[3] / mean_measured_mm
    } else {
        f64::NAN
    };
    Ok(MeasuredComparison {
        cases,
        stats,
        mean_measured_mm,
        mean_deviation_share,
        thesis: THESIS_TABLE_5_2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stiffness::studies::{VerificationCase, VerificationReport};

    fn report() -> VerificationReport {
        let case = |case: u32, d: [f64; 3]| VerificationCase {
            case,
            position: case.div_ceil(3),
            position_m: [0.0; 3],
            joints_deg: [0.0; 3],
            model_tcp_mm: [0.0; 3],
            axis: ["x", "y", "z"][(case as usize - 1) % 3].into(),
            force_n: [0.0; 3],
            modelled_mm: d,
            along_load_mm: 0.0,
            measured_mm: None,
            deviation_mm: None,
        };
        VerificationReport {
            cases: vec![case(1, [1.0, 0.0, 0.0]), case(2, [0.0, 0.5, 0.0])],
            notes: vec![],
            measured: None,
        }
    }

    #[test]
    fn the_statistics_are_those_of_table_5_2() {
        // Case 1 off by (0.3, 0.4, 0) (norm 0.5), case 2 by (0, 0, 0.1).
        let measured =
            parse_measured("case,dx_mm,dy_mm,dz_mm\n1,1.3,0.4,0\n2,0,0.5,0.1\n").unwrap();
        let c = compare(&report(), &measured).unwrap();
        let tol = 1e-12;
        assert!((c.stats.min_mm[3] - 0.1).abs() < tol);
        assert!((c.stats.max_mm[3] - 0.5).abs() < tol);
        assert!((c.stats.mean_mm[3] - 0.3).abs() < tol);
        assert!((c.stats.mean_mm[0] - 0.15).abs() < tol);
        assert!((c.stats.max_mm[2] - 0.1).abs() < tol);
        // Mean measured norm: (|(1.3, 0.4, 0)| + |(0, 0.5, 0.1)|) / 2.
        let m = (1.3f64.hypot(0.4) + 0.5f64.hypot(0.1)) / 2.0;
        assert!((c.mean_measured_mm - m).abs() < tol);
        assert!((c.mean_deviation_share - 0.3 / m).abs() < tol);
        assert_eq!(c.thesis, THESIS_TABLE_5_2);
    }

    #[test]
    fn bad_rows_are_named_by_line_and_column() {
        let e = parse_measured("case,dx_mm,dy_mm,dz_mm\n0,1,0,0\n3,x,0,0\n4,1,0,0\n4,1,0,0\n")
            .unwrap_err();
        let at = |line: usize| e.iter().find(|x| x.line == line).unwrap();
        assert!(at(2).message.contains("1 to 24"), "{e:?}");
        assert_eq!(at(3).column.as_deref(), Some("dx_mm"));
        assert!(at(5).message.contains("already on line 4"), "{e:?}");
        let e = parse_measured("case,dx_mm,dy_mm\n1,0,0\n").unwrap_err();
        assert_eq!(e[0].column.as_deref(), Some("dz_mm"));
        let e = parse_measured("case,dx_mm,dy_mm,dz_mm\n1,900,0,0\n").unwrap_err();
        assert!(e[0].message.contains("unit mistake"), "{e:?}");
        assert!(compare(&report(), &[]).is_err());
    }
}
