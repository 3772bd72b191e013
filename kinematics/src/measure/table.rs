//! A small CSV reader for the measurement files (sphere-fit paths, marks, raw bursts, drift).
//!
//! It shares the error collection ([`Errors`]) and message helpers of the campaign reader
//! and follows the same rules (RFC 4180 quotes with `""` inside, quoted fields may span lines,
//! LF or CRLF, a leading BOM ignored, blank lines skipped but counted) and the same error
//! type, [`CsvError`], so that every problem is reported with its line and column in the
//! same words as for campaigns.

use std::collections::HashMap;

use crate::campaign::{number_cell, table_start, TableStart};
pub(crate) use crate::campaign::{shown, Errors};

/// One data record: the physical line it starts on and its fields (quotes removed).
#[derive(Debug, Clone)]
pub(crate) struct Record {
    pub line: usize,
    pub cells: Vec<String>,
}

/// A checked header and the data records whose field count matches it.
pub(crate) struct Table {
    pub header_line: usize,
    pub names: Vec<String>,
    index: HashMap<String, usize>,
    pub rows: Vec<Record>,
}

impl Table {
    /// Position of a column, if the header has it.
    pub fn col(&self, name: &str) -> Option<usize> {
        self.index.get(name).copied()
    }

    /// A required column, or an error on the header line naming it.
    pub fn required(&self, name: &str, errors: &mut Errors) -> Option<usize> {
        let col = self.col(name);
        if col.is_none() {
            let message = match self.names.iter().find(|n| n.to_lowercase() == name) {
                Some(found) => format!(
                    "missing required column (found {:?}; column names are lower case)",
                    shown(found)
                ),
                None => "missing required column".to_string(),
            };
            errors.push(self.header_line, Some(name), message);
        }
        col
    }

    /// The cells of one record, with the error reporting every table shares.
    pub fn cells<'t, 'e>(&'t self, record: &'t Record, errors: &'e mut Errors) -> Cells<'t, 'e> {
        Cells {
            line: record.line,
            cells: &record.cells,
            names: &self.names,
            errors,
            ok: true,
        }
    }
}

/// Reads the header and the records. None when nothing further can be checked (empty file,
/// unreadable header, wrong delimiter).
pub(crate) fn read_table(text: &str, errors: &mut Errors) -> Option<Table> {
    let TableStart {
        line,
        names,
        index,
        records,
    } = table_start(text, errors)?;
    let mut rows = Vec::new();
    let mut any = false;
    for raw in records {
        any = true;
        if errors.is_full() {
            break;
        }
        if let Some(e) = raw.error {
            errors.push(e.line, names.get(e.field).map(String::as_str), e.message);
            continue;
        }
        if raw.fields.len() != names.len() {
            errors.push(
                raw.line,
                None,
                format!(
                    "row has {} fields but the header has {}",
                    raw.fields.len(),
                    names.len()
                ),
            );
            continue;
        }
        rows.push(Record {
            line: raw.line,
            cells: raw.fields.into_iter().map(|f| f.text).collect(),
        });
    }
    if !any {
        errors.push(line, None, "no data rows");
    }
    Some(Table {
        header_line: line,
        names,
        index,
        rows,
    })
}

/// The cells of one data row; a failed check records an error and clears `ok`.
pub(crate) struct Cells<'t, 'e> {
    pub line: usize,
    cells: &'t [String],
    names: &'t [String],
    pub errors: &'e mut Errors,
    pub ok: bool,
}

impl<'t> Cells<'t, '_> {
    pub fn fail(&mut self, col: usize, message: String) {
        self.ok = false;
        let name = self.names.get(col).map(String::as_str);
        self.errors.push(self.line, name, message);
    }

    pub fn raw(&self, col: usize) -> &'t str {
        self.cells.get(col).map_or("", |s| s.as_str())
    }

    fn name(&self, col: usize) -> &str {
        self.names.get(col).map_or("", String::as_str)
    }

    /// A non-empty label.
    pub fn label(&mut self, col: Option<usize>) -> Option<String> {
        let Some(col) = col else {
            self.ok = false;
            return None;
        };
        let text = self.raw(col).trim();
        if text.is_empty() {
            let message = format!("{} label is empty", self.name(col));
            self.fail(col, message);
            return None;
        }
        Some(text.to_string())
    }

    /// A finite number; an empty cell is an error only when `required`.
    pub fn number(&mut self, col: Option<usize>, required: bool) -> Option<f64> {
        let Some(col) = col else {
            if required {
                self.ok = false;
            }
            return None;
        };
        match number_cell(self.raw(col)) {
            Ok(Some(v)) => Some(v),
            Ok(None) => {
                if required {
                    self.fail(col, "empty cell; a number is required".into());
                }
                None
            }
            Err(message) => {
                self.fail(col, message);
                None
            }
        }
    }

    /// x, y, z, each finite and the point within `limit_mm` of the origin.
    pub fn point(&mut self, cols: [Option<usize>; 3], limit_mm: f64) -> Option<[f64; 3]> {
        let x = self.number(cols[0], true);
        let y = self.number(cols[1], true);
        let z = self.number(cols[2], true);
        let p = [x?, y?, z?];
        let norm = p[0].hypot(p[1]).hypot(p[2]);
        if norm > limit_mm {
            if let Some(col) = cols[0] {
                self.fail(
                    col,
                    format!(
                        "point ({}, {}, {}) is {norm:.1} mm from the origin, beyond {limit_mm} mm \
                         (a unit mistake?)",
                        p[0], p[1], p[2]
                    ),
                );
            }
            return None;
        }
        Some(p)
    }

    /// A non-negative integer written plainly.
    pub fn index(&mut self, col: Option<usize>) -> Option<u64> {
        let col = col?;
        let text = self.raw(col).trim();
        let parsed = if !text.is_empty() && text.bytes().all(|b| b.is_ascii_digit()) {
            text.parse::<u64>().ok()
        } else {
            None
        };
        if parsed.is_none() {
            let message = format!(
                "{} must be a non-negative integer, got {:?}",
                self.name(col),
                shown(text)
            );
            self.fail(col, message);
        }
        parsed
    }
}
