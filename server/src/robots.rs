//! Robot description files (the modified DH table of a serial robot of one's own), JSON or
//! TOML: one reader for `--model-file` and for `POST /api/robots`, so both give the same
//! messages (file, line and column) and the same checks.

use kinematics::mdh::RobotDescription;

/// The text formats a robot file may be in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotFormat {
    Json,
    Toml,
}

/// Why a robot file was refused: where (1-based line and column, when the text itself
/// could not be read) and what.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotFileError {
    pub line: Option<usize>,
    pub column: Option<usize>,
    pub message: String,
}

impl std::fmt::Display for RobotFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.line, self.column) {
            (Some(l), Some(c)) => write!(
                f,
                "robot description, line {l}, column {c}: {}",
                self.message
            ),
            _ => write!(f, "robot description: {}", self.message),
        }
    }
}

/// Line and column (1-based) of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Reads and checks a robot description; the error names line and column when the text
/// cannot be read, the field or parameter when a value is wrong.
pub fn parse_robot(text: &str, format: RobotFormat) -> Result<RobotDescription, RobotFileError> {
    let desc: RobotDescription = match format {
        RobotFormat::Json => serde_json::from_str(text).map_err(|e| {
            // A file in another format fails on its first character: say what was expected
            // rather than what the JSON parser wanted there.
            let start = text.trim_start();
            let message = if start.starts_with('<') {
                "not JSON: this looks like XML (a URDF?), which is not read; a robot file is a \
                 JSON robot description, or TOML when its name ends in .toml"
                    .to_string()
            } else if !start.is_empty() && !start.starts_with('{') {
                format!(
                    "not JSON ({e}); a robot file is a JSON robot description, or TOML when its \
                     name ends in .toml"
                )
            } else {
                e.to_string()
            };
            RobotFileError {
                line: Some(e.line()),
                column: Some(e.column()),
                message,
            }
        })?,
        RobotFormat::Toml => toml::from_str(text).map_err(|e| {
            let (line, column) = match e.span() {
                Some(span) => {
                    let (l, c) = line_column(text, span.start);
                    (Some(l), Some(c))
                }
                None => (None, None),
            };
            RobotFileError {
                line,
                column,
                message: e.message().to_string(),
            }
        })?,
    };
    // The description's own checks name it already.
    let checked = |e: kinematics::mdh::RobotError| RobotFileError {
        line: None,
        column: None,
        message: e
            .to_string()
            .trim_start_matches("robot description: ")
            .to_string(),
    };
    desc.validate().map_err(checked)?;
    // The model must build (its fixed/free names exist).
    kinematics::mdh::MdhModel::new(desc.clone()).map_err(checked)?;
    Ok(desc)
}

/// The rules for a robot kept by the server under its name: not a built-in model's name,
/// and a name that is safe in paths and file names.
pub fn check_stored_name(desc: &RobotDescription) -> Result<(), String> {
    if kinematics::MODEL_NAMES.contains(&desc.name.as_str()) {
        return Err(format!(
            "name: '{}' is a built-in model; give the robot a name of its own",
            desc.name
        ));
    }
    if desc.name.trim().is_empty()
        || desc.name.len() > 64
        || !desc
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
    {
        return Err(format!(
            "name: '{}' must be 1 to 64 letters, digits, '-', '_' or '.'",
            desc.name
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file in another format than the one its name says is named as such, not answered
    /// with the JSON parser's wish at line 1; the description's own checks are not
    /// prefixed twice.
    #[test]
    fn a_robot_file_in_another_format_says_what_is_expected() {
        let urdf = parse_robot(
            "<?xml version=\"1.0\"?>\n<robot name=\"r\"/>",
            RobotFormat::Json,
        )
        .unwrap_err();
        assert!(urdf.message.contains("looks like XML (a URDF?)"), "{urdf}");
        let toml = parse_robot("name = \"r\"\n[[joints]]\n", RobotFormat::Json).unwrap_err();
        assert!(toml.message.starts_with("not JSON ("), "{toml}");
        assert!(
            toml.message.contains("TOML when its name ends in .toml"),
            "{toml}"
        );
        let unnamed = parse_robot(
            r#"{"name": " ", "joints": [{"a_mm": 0, "alpha_deg": 0, "d_mm": 0, "theta_deg": 0}]}"#,
            RobotFormat::Json,
        )
        .unwrap_err();
        assert_eq!(unnamed.to_string(), "robot description: empty name");
    }

    /// A fixed-length list with a number too many or too few is refused with its field and
    /// both counts, in JSON and in TOML alike (serde's own reading said "trailing characters"
    /// in JSON and dropped the extra number of a TOML file); `null` is no gravity given.
    #[test]
    fn a_list_of_the_wrong_length_is_named() {
        let joint = r#"[{"a_mm": 0, "alpha_deg": 0, "d_mm": 100, "theta_deg": 0}]"#;
        let json = |field: &str| format!(r#"{{"name": "r", "joints": {joint}, {field}}}"#);
        for (field, says) in [
            (
                r#""gravity": [1, 0, 0, 0]"#,
                "gravity: 4 numbers where 3 (x, y, z) are expected",
            ),
            (
                r#""payload_com_mm": [1, 2]"#,
                "payload_com_mm: 2 numbers where 3",
            ),
            (r#""tool_mm": [1, 2, 3, 4]"#, "tool_mm: 4 numbers where 3"),
            (r#""base": [0, 0, 0]"#, "base: 3 numbers where 6"),
        ] {
            let err = parse_robot(&json(field), RobotFormat::Json).unwrap_err();
            assert!(err.message.contains(says), "{field}: {err}");
        }
        let null = parse_robot(&json(r#""gravity": null"#), RobotFormat::Json).unwrap();
        assert_eq!(null.gravity, None);
        let given = parse_robot(&json(r#""gravity": [-1, 0, 0]"#), RobotFormat::Json).unwrap();
        assert_eq!(given.gravity, Some([-1.0, 0.0, 0.0]));
        let toml = "name = \"r\"\ngravity = [1, 0, 0, 0]\n[[joints]]\nd_mm = 100\n";
        let err = parse_robot(toml, RobotFormat::Toml).unwrap_err();
        assert!(
            err.message
                .contains("gravity: 4 numbers where 3 (x, y, z) are expected"),
            "{err}"
        );
    }
}
