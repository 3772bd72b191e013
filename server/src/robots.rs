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

/// Reads and checks a robot description; the error names line and column when the text
/// cannot be read, the field or parameter when a value is wrong.
pub fn parse_robot(text: &str, format: RobotFormat) -> Result<RobotDescription, String> {
    let desc: RobotDescription = match format {
        RobotFormat::Json => RobotDescription::from_json(text).map_err(|e| e.to_string())?,
        RobotFormat::Toml => toml::from_str(text).map_err(|e| {
            // The toml crate's message: "TOML parse error at line L, column C", the line
            // with a caret, then what is wrong; kept as one line without the picture.
            let text = e.to_string();
            let lines: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect();
            match (lines.first(), lines.last()) {
                (Some(head), Some(what)) if lines.len() > 1 => {
                    format!("robot description, {head}: {what}")
                }
                _ => format!("robot description: {}", text.trim()),
            }
        })?,
    };
    desc.validate().map_err(|e| e.to_string())?;
    // The model must build (its fixed/free names exist).
    kinematics::mdh::MdhModel::new(desc.clone()).map_err(|e| e.to_string())?;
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
