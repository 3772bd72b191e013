//! Sphere fit of the adapter LEDs: the TCP is the centre of the spheres that the LEDs trace
//! while the adapter turns about the three wrist axes (thesis 4.3, Figure 4-9; the wrist
//! centre is the end-effector position of the PARAGRIP arm).
//!
//! Per LED: an algebraic (linear) fit gives the start, a geometric least-squares fit of the
//! distances |p - c| - r refines it (the algebraic fit weights points by their distance and is
//! biased on short arcs; the geometric fit is the maximum-likelihood fit for isotropic
//! noise). Then one joint fit of a common centre with one radius per LED: all LEDs turn about
//! the same point, so the joint centre uses every point and is the reported TCP, with its
//! standard deviation from the covariance sigma^2 (J^T J)^-1.

use nalgebra::{DMatrix, DVector, Vector3};
use serde::{Deserialize, Serialize};

use super::table::{read_table, Errors};
use super::{covariance, least_squares, principal_extents, MeasureError, CAMERA_RANGE_MM};
use crate::campaign::CsvError;

/// The points of one LED, in file order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LedPath {
    pub led: String,
    /// First and last line of the file with this LED.
    pub lines: [usize; 2],
    pub points_mm: Vec<[f64; 3]>,
}

/// Limits of the sphere fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SphereFitOptions {
    /// A path covering less arc than this (seen from its centre) gets a warning: the centre
    /// is then poorly determined along the path's mean direction.
    pub min_arc_deg: f64,
    /// Fewest points per LED (4 determine a sphere; more give a residual and a std).
    pub min_points: usize,
    /// A principal rms extent of a path below this (or below 1e-3 of the largest) counts as
    /// flat: at the noise level of an optical CMM (thesis Table 4-2: 0.025-0.09 mm, 2 sigma)
    /// such a direction carries no information.
    pub min_extent_mm: f64,
    /// The fit is refused when the centre's standard deviation exceeds this fraction of the
    /// radius: the path is then too flat or too short for any centre to mean something.
    pub max_relative_std: f64,
}

impl Default for SphereFitOptions {
    fn default() -> Self {
        SphereFitOptions {
            min_arc_deg: 60.0,
            min_points: 6,
            min_extent_mm: 0.05,
            max_relative_std: 0.1,
        }
    }
}

/// The sphere of one LED.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LedSphere {
    pub led: String,
    pub center_mm: [f64; 3],
    pub radius_mm: f64,
    /// Rms distance of the path to the sphere.
    pub rms_mm: f64,
    /// Largest angle between two points of the path seen from the centre (180 when the
    /// path reaches opposite points).
    pub arc_deg: f64,
    pub center_std_mm: [f64; 3],
    pub radius_std_mm: f64,
    /// Mean |distance to the sphere| (the thesis' "mean deviation of path and sphere",
    /// 0.05-0.08 mm for its measurements).
    pub mean_deviation_mm: f64,
    pub points: usize,
    pub lines: [usize; 2],
    /// Signed distance |p - c| - r of every point of the path to this LED's sphere, in file
    /// order (the picture of how well the path lies on its sphere).
    pub residuals_mm: Vec<f64>,
}

/// `paracal measure sphere-fit` result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SphereFitReport {
    pub leds: Vec<LedSphere>,
    /// The common centre of all LED spheres, fitted jointly, in the measurement frame.
    pub tcp_mm: [f64; 3],
    pub tcp_std_mm: [f64; 3],
    /// Radius of each LED in the joint fit, same order as `leds`.
    pub joint_radius_mm: Vec<f64>,
    /// Rms distance to the spheres in the joint fit.
    pub rms_mm: f64,
    pub points: usize,
    pub warnings: Vec<String>,
}

/// Reads `led, [t_s], x_mm, y_mm, z_mm` (other columns are ignored). LEDs in order of first
/// appearance; every problem with its line and column.
pub fn parse_led_paths(text: &str) -> Result<Vec<LedPath>, Vec<CsvError>> {
    let mut errors = Errors::default();
    let Some(table) = read_table(text, &mut errors) else {
        return Err(errors.finish());
    };
    let led = table.required("led", &mut errors);
    let xyz = ["x_mm", "y_mm", "z_mm"].map(|n| table.required(n, &mut errors));
    let t_s = table.col("t_s");
    let mut paths: Vec<LedPath> = Vec::new();
    for record in &table.rows {
        if errors.is_full() {
            break;
        }
        let mut row = table.cells(record, &mut errors);
        let label = row.label(led);
        let p = row.point(xyz, CAMERA_RANGE_MM);
        // t_s is read for the record's sake (and checked), the fit does not need time.
        row.number(t_s, false);
        let (true, Some(label), Some(p)) = (row.ok, label, p) else {
            continue;
        };
        match paths.iter_mut().find(|path| path.led == label) {
            Some(path) => {
                path.points_mm.push(p);
                path.lines[1] = record.line;
            }
            None => paths.push(LedPath {
                led: label,
                lines: [record.line, record.line],
                points_mm: vec![p],
            }),
        }
    }
    if errors.is_empty() {
        Ok(paths)
    } else {
        Err(errors.finish())
    }
}

/// Reads and fits a sphere-fit file.
pub fn sphere_fit_csv(
    text: &str,
    opts: &SphereFitOptions,
) -> Result<SphereFitReport, MeasureError> {
    let paths = parse_led_paths(text)?;
    sphere_fit(&paths, opts)
}

/// One LED's geometric fit, in coordinates shifted by the common origin.
struct Single {
    center: Vector3<f64>,
    radius: f64,
    center_std: [f64; 3],
    radius_std: f64,
    rms: f64,
    mean_dev: f64,
    residuals: Vec<f64>,
}

fn where_(path: &LedPath) -> String {
    format!(
        "LED {:?} (lines {}-{})",
        path.led, path.lines[0], path.lines[1]
    )
}

/// Closed-form start: |q|^2 = 2 c.q + d is linear in (c, d), with d = r^2 - |c|^2.
fn algebraic(points: &[Vector3<f64>]) -> Option<(Vector3<f64>, f64)> {
    let n = points.len();
    let a = DMatrix::from_fn(n, 4, |i, k| if k < 3 { 2.0 * points[i][k] } else { 1.0 });
    let b = DVector::from_fn(n, |i, _| points[i].norm_squared());
    let sol = a.svd(true, true).solve(&b, 1e-12).ok()?;
    let c = Vector3::new(sol[0], sol[1], sol[2]);
    let r2 = sol[3] + c.norm_squared();
    let r = if r2 > 0.0 {
        r2.sqrt()
    } else {
        points.iter().map(|p| (p - c).norm()).sum::<f64>() / n as f64
    };
    (c.iter().all(|v| v.is_finite()) && r.is_finite()).then_some((c, r))
}

/// Residuals |p - c_k| - r_k and their Jacobian for the LEDs `sets`; the parameters are
/// the centre (3) followed by one radius per set.
fn sphere_residuals(sets: &[&[Vector3<f64>]], x: &DVector<f64>) -> (DVector<f64>, DMatrix<f64>) {
    let n: usize = sets.iter().map(|s| s.len()).sum();
    let c = Vector3::new(x[0], x[1], x[2]);
    let mut r = DVector::zeros(n);
    let mut j = DMatrix::zeros(n, 3 + sets.len());
    let mut i = 0;
    for (k, set) in sets.iter().enumerate() {
        for p in set.iter() {
            let d = p - c;
            let dist = d.norm();
            r[i] = dist - x[3 + k];
            if dist > 0.0 {
                for a in 0..3 {
                    j[(i, a)] = -d[a] / dist;
                }
            }
            j[(i, 3 + k)] = -1.0;
            i += 1;
        }
    }
    (r, j)
}

fn fit_single(
    path: &LedPath,
    points: &[Vector3<f64>],
    opts: &SphereFitOptions,
) -> Result<Single, MeasureError> {
    let here = where_(path);
    if points.len() < opts.min_points.max(4) {
        return Err(MeasureError::degenerate(format!(
            "{here}: {} points; a sphere fit needs at least {}",
            points.len(),
            opts.min_points.max(4)
        )));
    }
    let (e, _) = principal_extents(points);
    let flat = |v: f64| v < (1e-3 * e[0]).max(opts.min_extent_mm);
    if e[0] < opts.min_extent_mm {
        return Err(MeasureError::degenerate(format!(
            "{here}: the points do not move (spread {:.4} mm); the adapter was not turned",
            e[0]
        )));
    }
    if flat(e[1]) {
        return Err(MeasureError::degenerate(format!(
            "{here}: the path is collinear (spread {:.3} mm along it, {:.4} mm across); a line \
             lies on no sphere; turn the adapter about the wrist axes",
            e[0], e[1]
        )));
    }
    if flat(e[2]) {
        return Err(MeasureError::degenerate(format!(
            "{here}: the path is planar (out-of-plane spread {:.4} mm): a circle lies on every \
             sphere centred on its axis, so the centre is undetermined; turn the adapter about \
             a second wrist axis",
            e[2]
        )));
    }
    let (c0, r0) = algebraic(points).ok_or_else(|| {
        MeasureError::degenerate(format!("{here}: the algebraic sphere fit is singular"))
    })?;
    let sets = [points];
    let fit = least_squares(DVector::from_vec(vec![c0.x, c0.y, c0.z, r0]), 200, |x| {
        sphere_residuals(&sets, x)
    })
    .ok_or_else(|| MeasureError::degenerate(format!("{here}: the sphere fit diverged")))?;
    let center = Vector3::new(fit.x[0], fit.x[1], fit.x[2]);
    let radius = fit.x[3];
    let cov = covariance(&fit).ok_or_else(|| {
        MeasureError::degenerate(format!(
            "{here}: the centre is undetermined (singular normal matrix)"
        ))
    })?;
    let center_std = [0, 1, 2].map(|a| cov[(a, a)].max(0.0).sqrt());
    let worst = center_std.iter().fold(0.0f64, |m, v| m.max(*v));
    if !(worst.is_finite() && radius.is_finite() && radius > 0.0)
        || worst > opts.max_relative_std * radius
    {
        return Err(MeasureError::degenerate(format!(
            "{here}: the centre is undetermined (std {worst:.3} mm for a radius of {radius:.3} mm): \
             the path is too flat or too short; turn the adapter about more than one wrist axis \
             and further"
        )));
    }
    let n = fit.residuals.len() as f64;
    Ok(Single {
        center,
        radius,
        center_std,
        radius_std: cov[(3, 3)].max(0.0).sqrt(),
        rms: (fit.residuals.norm_squared() / n).sqrt(),
        mean_dev: fit.residuals.iter().map(|v| v.abs()).sum::<f64>() / n,
        residuals: fit.residuals.iter().copied().collect(),
    })
}

/// Largest angle between two directions from `center` to the points, degrees. A path is
/// an ordered sequence, so an even thinning keeps its extremes to within one step.
fn arc_deg(points: &[Vector3<f64>], center: &Vector3<f64>) -> f64 {
    const MAX: usize = 1500;
    let stride = points.len().div_ceil(MAX).max(1);
    let dirs: Vec<Vector3<f64>> = points
        .iter()
        .step_by(stride)
        .filter_map(|p| (p - center).try_normalize(0.0))
        .collect();
    let mut min_dot = 1.0f64;
    for (i, a) in dirs.iter().enumerate() {
        for b in &dirs[i + 1..] {
            min_dot = min_dot.min(a.dot(b));
        }
    }
    min_dot.clamp(-1.0, 1.0).acos().to_degrees()
}

/// Fits every LED's sphere and their common centre.
pub fn sphere_fit(
    paths: &[LedPath],
    opts: &SphereFitOptions,
) -> Result<SphereFitReport, MeasureError> {
    if paths.is_empty() {
        return Err(MeasureError::degenerate("no LED paths"));
    }
    // Work relative to the centroid of all points: camera coordinates are metres away from
    // the origin and the normal equations lose digits otherwise.
    let all: Vec<Vector3<f64>> = paths
        .iter()
        .flat_map(|p| p.points_mm.iter().map(|q| Vector3::from(*q)))
        .collect();
    let origin = all.iter().fold(Vector3::zeros(), |a, p| a + p) / all.len().max(1) as f64;
    let shifted: Vec<Vec<Vector3<f64>>> = paths
        .iter()
        .map(|p| {
            p.points_mm
                .iter()
                .map(|q| Vector3::from(*q) - origin)
                .collect()
        })
        .collect();

    let mut warnings = Vec::new();
    let mut singles = Vec::new();
    let mut leds = Vec::new();
    for (path, points) in paths.iter().zip(&shifted) {
        let s = fit_single(path, points, opts)?;
        let arc = arc_deg(points, &s.center);
        if arc < opts.min_arc_deg {
            warnings.push(format!(
                "LED {:?}: the path covers {arc:.1} deg of arc, less than {:.0} deg; its centre \
                 is poorly determined along the path's mean direction (std {:.3}, {:.3}, {:.3} \
                 mm); turn the adapter further",
                path.led, opts.min_arc_deg, s.center_std[0], s.center_std[1], s.center_std[2]
            ));
        }
        let c = s.center + origin;
        leds.push(LedSphere {
            led: path.led.clone(),
            center_mm: [c.x, c.y, c.z],
            radius_mm: s.radius,
            rms_mm: s.rms,
            arc_deg: arc,
            center_std_mm: s.center_std,
            radius_std_mm: s.radius_std,
            mean_deviation_mm: s.mean_dev,
            points: points.len(),
            lines: path.lines,
            residuals_mm: s.residuals.clone(),
        });
        singles.push(s);
    }

    // Joint fit: start at the mean of the single centres with their radii.
    let k = singles.len();
    let c0 = singles.iter().fold(Vector3::zeros(), |a, s| a + s.center) / k as f64;
    let mut x0 = vec![c0.x, c0.y, c0.z];
    x0.extend(singles.iter().map(|s| s.radius));
    let sets: Vec<&[Vector3<f64>]> = shifted.iter().map(Vec::as_slice).collect();
    let fit = least_squares(DVector::from_vec(x0), 200, |x| sphere_residuals(&sets, x))
        .ok_or_else(|| MeasureError::degenerate("the joint sphere fit diverged"))?;
    if !fit.converged {
        warnings.push("the joint sphere fit stopped before converging".into());
    }
    let cov = covariance(&fit)
        .ok_or_else(|| MeasureError::degenerate("the common centre is undetermined"))?;
    let center = Vector3::new(fit.x[0], fit.x[1], fit.x[2]);
    let tcp_std = [0, 1, 2].map(|a| cov[(a, a)].max(0.0).sqrt());
    let tcp = center + origin;

    // All LEDs must turn about one point; a single centre far from the common one means
    // the adapter slipped, an LED was mislabelled or the wrist was not held still.
    for (s, led) in singles.iter().zip(&leds) {
        let d = s.center - center;
        let z = (0..3)
            .map(|a| d[a].abs() / (s.center_std[a].powi(2) + tcp_std[a].powi(2)).sqrt())
            .fold(0.0f64, f64::max);
        if z > 5.0 && d.norm() > 0.05 {
            warnings.push(format!(
                "LED {:?}: its sphere centre is {:.3} mm from the common centre ({z:.1} std): \
                 the LEDs do not turn about one point (adapter slipped, LED mislabelled, or the \
                 wrist moved)",
                led.led,
                d.norm()
            ));
        }
    }
    let n = fit.residuals.len();
    Ok(SphereFitReport {
        leds,
        tcp_mm: [tcp.x, tcp.y, tcp.z],
        tcp_std_mm: tcp_std,
        joint_radius_mm: fit.x.iter().skip(3).copied().collect(),
        rms_mm: (fit.residuals.norm_squared() / n as f64).sqrt(),
        points: n,
        warnings,
    })
}
