//! The measurement upload in the layouts labs have: `?format=jacobi&robot=ur5` (the Jacobi
//! `grid.csv`, UR5 or WAM; `&dif=` as `paracal import jacobi --dif`) and
//! `?format=landgraf&robot=ur10` (a Landgraf measurement file), converted by the importers of
//! `paracal import` (`kinematics::import`) into the campaign CSV that is then validated and
//! stored like any other. A file the importer refuses is a 422 with each problem's line and
//! column, and nothing is stored. The set keeps the converted campaign (what the jobs
//! read); its file name says what it was converted from.

use axum::http::StatusCode;
use kinematics::campaign::write_campaign;
use kinematics::import::{jacobi, landgraf, robot_for, DifSign};

use super::measurements::Upload;
use super::ApiError;

/// The upload's `format`, `robot` and `dif` query parameters.
pub struct FormatChoice<'a> {
    pub format: Option<&'a str>,
    pub robot: Option<&'a str>,
    pub dif: Option<&'a str>,
}

/// The upload as a campaign CSV: unchanged for `format=campaign` (the default), else
/// converted. Runs the importer on a blocking thread.
pub async fn to_campaign(upload: Upload, choice: FormatChoice<'_>) -> Result<Upload, ApiError> {
    let format = match choice.format {
        None | Some("campaign") => {
            if choice.robot.is_some() || choice.dif.is_some() {
                return Err(ApiError::unprocessable(
                    "robot, dif: only with format=jacobi or format=landgraf",
                ));
            }
            return Ok(upload);
        }
        Some(f) => f.to_string(),
    };
    let model = robot_for(&format, choice.robot)
        .map_err(|e| ApiError::unprocessable(format!("format, robot: {e}")))?;
    let sign = match (format.as_str(), choice.dif) {
        ("jacobi", Some(d)) => {
            DifSign::from_name(d).map_err(|e| ApiError::unprocessable(format!("dif: {e}")))?
        }
        ("jacobi", None) => DifSign::TargetMinusMeasured,
        (_, Some(_)) => return Err(ApiError::unprocessable("dif: only for format=jacobi")),
        (_, None) => DifSign::TargetMinusMeasured,
    };
    let robot = kinematics::Model::name(&model).to_string();
    let Upload {
        text,
        filename,
        size_bytes,
    } = upload;
    let f = format.clone();
    let converted = tokio::task::spawn_blocking(move || match f.as_str() {
        "jacobi" => jacobi(&text, &model, sign),
        _ => landgraf(&text, &model),
    })
    .await
    .map_err(ApiError::from)?;
    let imported = converted.map_err(|errors| {
        ApiError::csv(
            StatusCode::UNPROCESSABLE_ENTITY,
            &format!("the {format} file"),
            &errors,
        )
    })?;
    Ok(Upload {
        text: write_campaign(&imported.campaign),
        filename: Some(format!(
            "{} ({format} file for {robot}, converted to the campaign CSV)",
            filename.as_deref().unwrap_or("upload")
        )),
        size_bytes,
    })
}
