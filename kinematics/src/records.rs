//! The one CSV record reader of the crate, under the campaign reader ([`crate::campaign`]),
//! the measurement tables ([`crate::measure`]) and the importers ([`crate::import`], whose
//! Landgraf files are `;`-separated): RFC 4180 fields separated by the delimiter given, optionally in double
//! quotes with `""` for a quote inside, quoted fields may span lines, LF or CRLF line ends,
//! blank lines dropped but counted. It never fails: a problem is attached to the record it
//! occurs in (line and field), so that each reader reports it with its column's name.

/// One field of a record as it stands in the file (quotes removed, `""` unescaped).
#[derive(Debug, Clone)]
pub(crate) struct Field {
    pub text: String,
    pub quoted: bool,
}

/// A problem found while splitting a record: where, and in which field.
#[derive(Debug, Clone)]
pub(crate) struct RecordError {
    pub line: usize,
    pub field: usize,
    pub message: String,
}

/// One record (a row, or the header) and the physical line it starts on.
#[derive(Debug, Clone)]
pub(crate) struct Record {
    pub line: usize,
    pub fields: Vec<Field>,
    /// The first problem met in this record, if any; such a record is not used.
    pub error: Option<RecordError>,
}

/// The record being read.
struct Builder {
    line: usize,
    fields: Vec<Field>,
    field: String,
    quoted: bool,
    in_quotes: bool,
    /// The closing quote of the current field has been seen.
    closed: bool,
    quote_line: usize,
    error: Option<RecordError>,
}

impl Builder {
    fn new(line: usize) -> Self {
        Builder {
            line,
            fields: Vec::new(),
            field: String::new(),
            quoted: false,
            in_quotes: false,
            closed: false,
            quote_line: line,
            error: None,
        }
    }

    fn fail(&mut self, line: usize, message: String) {
        if self.error.is_none() {
            self.error = Some(RecordError {
                line,
                field: self.fields.len(),
                message,
            });
        }
    }

    fn end_field(&mut self) {
        self.fields.push(Field {
            text: std::mem::take(&mut self.field),
            quoted: self.quoted,
        });
        self.quoted = false;
        self.closed = false;
    }

    /// Ends the record; blank lines (nothing but whitespace, no quotes) are dropped here.
    fn finish(mut self, records: &mut Vec<Record>) {
        self.end_field();
        let blank = self.error.is_none()
            && self.fields.len() == 1
            && self
                .fields
                .first()
                .is_some_and(|f| !f.quoted && f.text.trim().is_empty());
        if !blank {
            records.push(Record {
                line: self.line,
                fields: self.fields,
                error: self.error,
            });
        }
    }
}

/// Splits the text (BOM already removed) into records. Never fails: problems are attached
/// to the record they occur in, so that the caller can report them with a column name.
pub(crate) fn read_records(text: &str, delimiter: char) -> Vec<Record> {
    let mut records = Vec::new();
    let mut line = 1;
    let mut rec = Builder::new(line);
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        if rec.in_quotes {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    chars.next();
                    rec.field.push('"');
                } else {
                    rec.in_quotes = false;
                    rec.closed = true;
                }
            } else {
                if c == '\n' {
                    line += 1;
                }
                rec.field.push(c);
            }
            continue;
        }
        match c {
            c if c == delimiter => rec.end_field(),
            '\n' => {
                rec.finish(&mut records);
                line += 1;
                rec = Builder::new(line);
            }
            // CR of a CRLF line end: the LF that follows ends the record.
            '\r' if chars.peek() == Some(&'\n') => {}
            // A quote opens a quoted field when only whitespace precedes it in the field.
            '"' if !rec.quoted && rec.field.trim().is_empty() => {
                rec.field.clear();
                rec.quoted = true;
                rec.in_quotes = true;
                rec.quote_line = line;
            }
            ' ' | '\t' if rec.closed => {}
            _ if rec.closed => {
                rec.fail(line, format!("unexpected {c:?} after a closing quote"));
            }
            _ => rec.field.push(c),
        }
    }
    if rec.in_quotes {
        let quote_line = rec.quote_line;
        rec.fail(
            quote_line,
            "unterminated quote: the file ends inside a quoted field".into(),
        );
    }
    rec.finish(&mut records);
    records
}
