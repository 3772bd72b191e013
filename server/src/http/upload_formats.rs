//! The measurement upload in the layouts labs have: `?format=jacobi&robot=ur5` (the Jacobi
//! `grid.csv`, UR5 or WAM; `&dif=` as `paracal import jacobi --dif`) and
//! `?format=landgraf&robot=ur10` (a Landgraf measurement file), converted by the importers of
//! `paracal import` (`kinematics::import`) into the campaign CSV that is then validated and
//! stored like any other. A file the importer refuses is a 422 with each problem's line and
//! column, and nothing is stored. The set keeps the converted campaign (what the jobs
//! read); its file name says what it was converted from. Several Landgraf files in one form
//! become one campaign with a `setup` per file (`import::landgraf_setups`, as `paracal import
//! landgraf A.csv C.csv`), labelled by their file names.

use axum::http::StatusCode;
use kinematics::campaign::write_campaign;
use kinematics::import::{jacobi, landgraf, landgraf_setups, robot_for, DifSign};

use super::uploads::Upload;
use super::ApiError;

/// The upload's `format`, `robot` and `dif` query parameters.
pub struct FormatChoice<'a> {
    pub format: Option<&'a str>,
    pub robot: Option<&'a str>,
    pub dif: Option<&'a str>,
}

/// The setup label of each file: its file name without the extension when these differ,
/// else 1, 2, ... in order.
fn setup_labels(uploads: &[Upload]) -> Vec<String> {
    let stems = uploads
        .iter()
        .map(|u| {
            let name = u.filename.as_deref()?;
            let base = name.rsplit(['/', '\\']).next().unwrap_or(name);
            let stem = base.rsplit_once('.').map_or(base, |(s, _)| s).trim();
            (!stem.is_empty()).then(|| stem.replace(',', "_"))
        })
        .collect();
    kinematics::import::setup_labels(&[stems], uploads.len())
}

/// The upload as a campaign CSV: unchanged for `format=campaign` (the default), else
/// converted; several files only for `format=landgraf`. Runs the importer on a blocking
/// thread.
pub async fn to_campaign(
    mut uploads: Vec<Upload>,
    choice: FormatChoice<'_>,
) -> Result<Upload, ApiError> {
    if uploads.len() > 1 && choice.format != Some("landgraf") {
        return Err(ApiError::unprocessable(format!(
            "the form has {} files; only format=landgraf merges several files (one \
             instrument setup each): send the others one per upload",
            uploads.len()
        )));
    }
    if uploads.len() > 1 {
        return landgraf_files(uploads, choice.robot).await;
    }
    let Some(upload) = uploads.pop() else {
        return Err(ApiError::bad_request("the form has no file"));
    };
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

/// Several Landgraf files as one campaign, a `setup` per file.
async fn landgraf_files(uploads: Vec<Upload>, robot: Option<&str>) -> Result<Upload, ApiError> {
    let model = robot_for("landgraf", robot)
        .map_err(|e| ApiError::unprocessable(format!("format, robot: {e}")))?;
    let robot = kinematics::Model::name(&model).to_string();
    let labels = setup_labels(&uploads);
    let size_bytes = uploads.iter().map(|u| u.size_bytes).sum();
    let names: Vec<String> = uploads
        .iter()
        .enumerate()
        .map(|(k, u)| {
            u.filename
                .clone()
                .unwrap_or_else(|| format!("file {}", k + 1))
        })
        .collect();
    let texts: Vec<String> = uploads.into_iter().map(|u| u.text).collect();
    let converted = tokio::task::spawn_blocking(move || {
        let files: Vec<(String, &str)> = labels
            .into_iter()
            .zip(texts.iter().map(String::as_str))
            .collect();
        landgraf_setups(&files, &model)
    })
    .await
    .map_err(ApiError::from)?;
    let imported = converted.map_err(|(k, errors)| {
        ApiError::csv(
            StatusCode::UNPROCESSABLE_ENTITY,
            &format!("the landgraf file {}", names[k]),
            &errors,
        )
    })?;
    Ok(Upload {
        text: write_campaign(&imported.campaign),
        filename: Some(format!(
            "{} (landgraf files for {robot}, one setup each, converted to the campaign CSV)",
            names.join(" + ")
        )),
        size_bytes,
    })
}
