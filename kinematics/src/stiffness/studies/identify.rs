//! Stiffness identification from load tests (section 5.4.1).

use super::*;

/// One load test of an arm, in the form of Table 9-5 / 9-6: a pose, a modification of the
/// structure, a force at a point and the displacement measured along one axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadTest {
    pub joints_deg: [f64; 3],
    /// Link 3 (and joints B, C) removed.
    #[serde(default)]
    pub without_link3: bool,
    /// Drive D0 bridged by a rigid connection.
    #[serde(default)]
    pub d0_fixed: bool,
    /// `joint_a`, `joint_b` or `tcp`.
    pub at: String,
    pub force_n: [f64; 3],
    /// `x`, `y` or `z`.
    pub axis: String,
    pub measured_mm: f64,
}

/// `paracal stiffness identify` and the `stiffness_identify` job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StiffnessIdentifyRequest {
    /// Values to identify ([`ArmParam::name`]); the thesis fitted drives 1, 4, D0 and link 5.
    #[serde(default = "default_identify_values")]
    pub values: Vec<String>,
    /// The load tests; `None`: the eight of Table 9-6.
    #[serde(default)]
    pub cases: Option<Vec<LoadTest>>,
    /// Nelder-Mead iterations at most.
    #[serde(default = "default_identify_iterations")]
    pub iterations: u64,
    /// Also predict each test from the values identified on all the other tests (leave one
    /// out): how well the identified model predicts a test it was not fitted to.
    #[serde(default)]
    pub cross_validate: bool,
}

fn default_identify_values() -> Vec<String> {
    ["drive1", "drive4", "d0_tilt", "d0_main", "link5"]
        .map(String::from)
        .to_vec()
}

fn default_identify_iterations() -> u64 {
    300
}

impl Default for StiffnessIdentifyRequest {
    fn default() -> Self {
        StiffnessIdentifyRequest {
            values: default_identify_values(),
            cases: None,
            iterations: default_identify_iterations(),
            cross_validate: false,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentifiedStiffness {
    pub name: String,
    pub unit: String,
    /// The model's value before (Table 9-4 as read, `docs/stiffness.md`).
    pub start: f64,
    pub identified: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentifiedCase {
    pub case: usize,
    pub measured_mm: f64,
    pub before_mm: f64,
    pub after_mm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StiffnessIdentifyReport {
    /// `table_9_6` or `given`.
    pub source: String,
    pub values: Vec<IdentifiedStiffness>,
    pub cases: Vec<IdentifiedCase>,
    /// R of eq. 5.56 before and after.
    pub residual_before: f64,
    pub residual_after: f64,
    pub iterations: u64,
    /// With `cross_validate`: each test predicted from the values identified without it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cross_validation: Option<CrossValidation>,
    /// Values the fit took more than [`RUNAWAY`] times (or less than its inverse) their
    /// start: the tests hardly hold them there.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// A value identified more than this factor away from its start has run away: a joint or
/// element made 100 times stiffer (or softer) than the drawings say is not a calibration of
/// it but a sign that the tests do not load it (near-rigid, its share of every test near
/// zero) or that a compliance the model lacks is being put into it. In the thesis' own fit
/// of Table 9-6 the values stay within a few times their Table 9-4 starts.
pub const RUNAWAY: f64 = 100.0;

/// The warnings for values that ran away ([`RUNAWAY`]).
fn runaway_warnings(values: &[IdentifiedStiffness]) -> Vec<String> {
    values
        .iter()
        .filter(|v| {
            let ratio = v.identified / v.start;
            v.start != 0.0 && !(1.0 / RUNAWAY..=RUNAWAY).contains(&ratio.abs())
        })
        .map(|v| {
            format!(
                "{} went from {:.4e} to {:.4e} {} ({:.1e} times its start): the load tests hardly \
                 hold it there; fix it (leave it out of the values) or add tests that load it",
                v.name,
                v.start,
                v.identified,
                v.unit,
                v.identified / v.start
            )
        })
        .collect()
}

/// Leave-one-out cross-validation of the identification: for each test the values are
/// identified again on every other test (the same start, values and iterations), and the
/// test is modelled with them. In-sample agreement (`cases[].after_mm`) says how well the
/// values fit the tests; this says how well they predict one they did not see.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrossValidation {
    /// One per test, in the order of the report's `cases`.
    pub cases: Vec<HeldOutCase>,
    /// How many tests could be predicted (the others are named with the reason).
    pub predicted: usize,
    /// R of eq. 5.56 over the predicted tests, their predictions against their measurements
    /// (`None` when no test could be predicted).
    pub residual: Option<f64>,
    /// Mean and largest |predicted - measured| (mm) over the predicted tests.
    pub mean_deviation_mm: Option<f64>,
    pub max_deviation_mm: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldOutCase {
    pub case: usize,
    pub measured_mm: f64,
    /// Modelled with the values identified on all the other tests; `None` when those tests
    /// cannot determine the values (`not_predicted` says why).
    pub predicted_mm: Option<f64>,
    /// Values that no other test sees: only this test determines them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub only_this_test_sees: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub not_predicted: Option<String>,
}

/// The most load tests an identification takes.
pub const MAX_LOAD_TESTS: usize = 1000;

impl StiffnessIdentifyRequest {
    /// The parameters and load cases, or a message naming the offending field.
    pub fn validate(&self) -> Result<(Vec<ArmParam>, Vec<arm::LoadCase>), String> {
        let mut params = Vec::new();
        for name in &self.values {
            let p = ArmParam::from_name(name).ok_or_else(|| {
                let all: Vec<&str> = ArmParam::ALL.iter().map(|p| p.name()).collect();
                format!("values: unknown value '{name}' (one of {})", all.join(", "))
            })?;
            if params.contains(&p) {
                return Err(format!("values: '{name}' is given twice"));
            }
            params.push(p);
        }
        if params.is_empty() {
            return Err("values: give at least one value to identify".into());
        }
        if !(1..=100_000).contains(&self.iterations) {
            return Err(format!(
                "iterations: {} is out of range 1..=100000",
                self.iterations
            ));
        }
        if self
            .cases
            .as_ref()
            .is_some_and(|c| c.len() > MAX_LOAD_TESTS)
        {
            return Err(format!(
                "cases: {} load tests, at most {MAX_LOAD_TESTS} are taken (each evaluation \
                 of R solves every test, and the cross-validation fits once per test)",
                self.cases.as_ref().map_or(0, Vec::len)
            ));
        }
        let cases = match &self.cases {
            None => arm::load_cases(),
            Some(tests) => tests
                .iter()
                .enumerate()
                .map(|(i, t)| load_test_case(i, t))
                .collect::<Result<Vec<_>, _>>()?,
        };
        if cases.len() < params.len() {
            return Err(format!(
                "cases: {} load tests cannot determine {} values",
                cases.len(),
                params.len()
            ));
        }
        Ok((params, cases))
    }
}

fn load_test_case(i: usize, t: &LoadTest) -> Result<arm::LoadCase, String> {
    let field = |f: &str| format!("cases[{i}].{f}");
    // Angles as DATA.md bounds encoder readings.
    if t.joints_deg
        .iter()
        .any(|v| !v.is_finite() || v.abs() > 360.0)
    {
        return Err(format!(
            "{}: angles must be finite and within -360..360 deg",
            field("joints_deg")
        ));
    }
    // A load test loads the arm elastically: a dial indicator's test of Table 9-5 takes
    // 100 N and gives millimetres. 100 kN or a metre is no such test (and would only show
    // the linear model far outside where it holds).
    if t.force_n.iter().any(|v| !v.is_finite() || v.abs() > 1e5)
        || t.force_n.iter().all(|&v| v == 0.0)
    {
        return Err(format!(
            "{}: must be finite, not zero and at most 1e5 N per component",
            field("force_n")
        ));
    }
    if !t.measured_mm.is_finite() || t.measured_mm == 0.0 || t.measured_mm.abs() > 1000.0 {
        return Err(format!(
            "{}: must be finite, not zero (eq. 5.54 divides by it) and at most 1000 mm",
            field("measured_mm")
        ));
    }
    let at = match t.at.as_str() {
        "joint_a" => arm::LoadPoint::JointA,
        "joint_b" => arm::LoadPoint::JointB,
        "tcp" => arm::LoadPoint::Tcp,
        other => {
            return Err(format!(
                "{}: '{other}' is not joint_a, joint_b or tcp",
                field("at")
            ))
        }
    };
    let axis = match t.axis.as_str() {
        "x" => 0,
        "y" => 1,
        "z" => 2,
        other => return Err(format!("{}: '{other}' is not x, y or z", field("axis"))),
    };
    if t.without_link3 && at == arm::LoadPoint::Tcp {
        // Without link 3 the TCP hangs on joint A alone: a mechanism under any TCP load.
        return Err(format!(
            "{}: a load at the TCP needs link 3 (without_link3 is set)",
            field("at")
        ));
    }
    Ok(arm::LoadCase {
        case: i as u32 + 1,
        joints_deg: t.joints_deg,
        config: ArmConfig {
            without_link3: t.without_link3,
            d0_fixed: t.d0_fixed,
            link5_fixed: false,
        },
        at,
        force: t.force_n,
        axis,
        measured_mm: t.measured_mm,
        thesis_modelled_mm: f64::NAN,
    })
}

/// How each test sees each value: `sens[p][c]`, the change of test `c`'s modelled
/// displacement (mm, from `before`, modelled with `a`) when value `p` is doubled; 0 where
/// the change is below rounding or the doubled model does not solve.
fn sensitivities(
    a: &ArmStiffness,
    params: &[ArmParam],
    cases: &[arm::LoadCase],
    before: &[f64],
) -> Vec<Vec<f64>> {
    params
        .iter()
        .map(|p| {
            let mut changed = a.clone();
            p.set(&mut changed, 2.0 * p.get(a));
            cases
                .iter()
                .zip(before)
                .map(|(c, &b)| match arm::model_load_case(&changed, c) {
                    Ok(m) if (m - b).abs() > 1e-9 * b.abs().max(1e-6) => m - b,
                    _ => 0.0,
                })
                .collect()
        })
        .collect()
}

/// The values the tests `rows` do not tell apart, or `None` when they tell every value from
/// the others: the matrix of their sensitivities (tests x values, each value's column scaled
/// to unit norm) has full column rank. A value no test sees, or values whose changes move
/// every test in one proportion, leave it short, and a fit on those tests would keep part of
/// the start. The values named are those of the combination the tests do not see (its
/// components above 0.1).
fn inseparable(sens: &[Vec<f64>], rows: &[usize]) -> Option<Vec<usize>> {
    let m = sens.len();
    let mut j = nalgebra::DMatrix::<f64>::zeros(rows.len(), m);
    for (col, s) in sens.iter().enumerate() {
        let norm = rows.iter().map(|&r| s[r] * s[r]).sum::<f64>().sqrt();
        if norm == 0.0 {
            return Some(vec![col]);
        }
        for (row, &r) in rows.iter().enumerate() {
            j[(row, col)] = s[r] / norm;
        }
    }
    if rows.len() < m {
        return Some((0..m).collect());
    }
    let svd = j.svd(false, true);
    let v_t = svd.v_t.as_ref()?;
    let (k, smallest) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    // Unit columns: two at an angle theta give a smallest singular value of about theta /
    // sqrt(2) beside a largest of about sqrt(2). Below 1e-3 of the largest (columns parallel
    // within about 2 mrad, sensitivities proportional to 0.2 %), a load-dependent bearing's
    // slight nonlinearity is all that tells them apart, not what the tests measure.
    if *smallest > 1e-3 * svd.singular_values.max() {
        return None;
    }
    Some((0..m).filter(|&c| v_t[(k, c)].abs() > 0.1).collect())
}

fn names(params: &[ArmParam], which: &[usize]) -> String {
    which
        .iter()
        .map(|&i| params[i].name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Identifies the requested stiffness values from load tests (section 5.4.1: Nelder-Mead on
/// R of eq. 5.52-5.56, as the thesis does with fminsearch), starting from `a`. With
/// `cross_validate`, the leave-one-out identifications run through `runner`, one test per
/// unit, `progress` told after each; `Err("cancelled")` when the runner was cancelled
/// before they all ran.
pub fn identify_report(
    a: &ArmStiffness,
    req: &StiffnessIdentifyRequest,
    runner: &dyn Runner,
    progress: StudyProgress,
) -> Result<StiffnessIdentifyReport, String> {
    let (params, cases) = req.validate()?;
    let before: Vec<f64> = cases
        .iter()
        .map(|c| arm::model_load_case(a, c))
        .collect::<Result<_, _>>()
        .map_err(|e| format!("the model cannot solve a load test before the fit: {e}"))?;
    // A value that none of the tests sees cannot be identified from them: say so instead of
    // returning its start value as if it were a result.
    let sens = sensitivities(a, &params, &cases, &before);
    for (p, by) in params.iter().zip(&sens) {
        if by.iter().all(|&s| s == 0.0) {
            return Err(format!(
                "values: '{}' does not change any of the load tests (doubled, every modelled \
                 displacement stays the same); it cannot be identified from them",
                p.name()
            ));
        }
    }
    let all: Vec<usize> = (0..cases.len()).collect();
    if let Some(which) = inseparable(&sens, &all) {
        return Err(format!(
            "values: the load tests do not tell {} apart (they move every test only in one \
             proportion); identify fewer of them or add tests that load them differently",
            names(&params, &which)
        ));
    }
    let stop = || runner.cancelled();
    let fit = identify_arm_stiffness_until(a, &params, &cases, req.iterations, &stop)
        .map_err(|e| format!("identification failed: {e}"))?;
    let measured: Vec<f64> = cases.iter().map(|c| c.measured_mm).collect();
    let cross_validation = if req.cross_validate {
        Some(cross_validate(
            a, req, &params, &cases, &sens, runner, progress,
        )?)
    } else {
        None
    };
    let values: Vec<IdentifiedStiffness> = params
        .iter()
        .map(|p| IdentifiedStiffness {
            name: p.name().into(),
            unit: p.unit().into(),
            start: p.get(a),
            identified: p.get(&fit.arm),
        })
        .collect();
    let warnings = runaway_warnings(&values);
    Ok(StiffnessIdentifyReport {
        source: if req.cases.is_some() {
            "given"
        } else {
            "table_9_6"
        }
        .into(),
        values,
        cases: cases
            .iter()
            .enumerate()
            .map(|(i, c)| IdentifiedCase {
                case: c.case as usize,
                measured_mm: c.measured_mm,
                before_mm: before[i],
                after_mm: fit.modelled_mm[i],
            })
            .collect(),
        residual_before: load_case_residual(&measured, &before),
        residual_after: fit.residual,
        iterations: fit.iterations,
        cross_validation,
        warnings,
    })
}

/// Each test left out in turn, the values identified on the others from the same start, the
/// test modelled with them. A test is not predicted when the other tests do not tell the
/// values apart (fewer tests than values, a value seen by this test alone, or values the
/// others move only together): the fit would leave part of the start in place, and the
/// "prediction" would be the start's, not the identification's. A fold whose fit or model
/// fails says so in its `not_predicted` and the others stand.
fn cross_validate(
    a: &ArmStiffness,
    req: &StiffnessIdentifyRequest,
    params: &[ArmParam],
    cases: &[arm::LoadCase],
    sens: &[Vec<f64>],
    runner: &dyn Runner,
    progress: StudyProgress,
) -> Result<CrossValidation, String> {
    let n = cases.len();
    let done = AtomicUsize::new(0);
    let folds = crate::runner::map(runner, n, &|i| {
        let held = held_out(a, req, params, cases, sens, i, &|| runner.cancelled());
        progress(done.fetch_add(1, Ordering::Relaxed) + 1, n);
        held
    });
    if runner.cancelled() {
        return Err("cancelled".into());
    }
    let held: Vec<HeldOutCase> = folds
        .into_iter()
        .enumerate()
        .map(|(i, f)| {
            f.unwrap_or_else(|| HeldOutCase {
                case: cases[i].case as usize,
                measured_mm: cases[i].measured_mm,
                predicted_mm: None,
                only_this_test_sees: Vec::new(),
                not_predicted: Some("the fit without this test did not finish".into()),
            })
        })
        .collect();
    let (measured, predicted): (Vec<f64>, Vec<f64>) = held
        .iter()
        .filter_map(|h| h.predicted_mm.map(|p| (h.measured_mm, p)))
        .unzip();
    let deviations: Vec<f64> = measured
        .iter()
        .zip(&predicted)
        .map(|(m, p)| (p - m).abs())
        .collect();
    let k = deviations.len();
    Ok(CrossValidation {
        predicted: k,
        residual: (k > 0).then(|| load_case_residual(&measured, &predicted)),
        mean_deviation_mm: (k > 0).then(|| deviations.iter().sum::<f64>() / k as f64),
        max_deviation_mm: deviations.iter().copied().reduce(f64::max),
        cases: held,
    })
}

/// Test `i` predicted from the values identified on all the other tests.
fn held_out(
    a: &ArmStiffness,
    req: &StiffnessIdentifyRequest,
    params: &[ArmParam],
    cases: &[arm::LoadCase],
    sens: &[Vec<f64>],
    i: usize,
    stop: &(dyn Fn() -> bool + Sync),
) -> HeldOutCase {
    let n = cases.len();
    let c = &cases[i];
    let only: Vec<String> = params
        .iter()
        .zip(sens)
        .filter(|(_, by)| by[i] != 0.0 && by.iter().enumerate().all(|(j, &s)| j == i || s == 0.0))
        .map(|(p, _)| p.name().to_string())
        .collect();
    let mut held = HeldOutCase {
        case: c.case as usize,
        measured_mm: c.measured_mm,
        predicted_mm: None,
        only_this_test_sees: only,
        not_predicted: None,
    };
    let others: Vec<usize> = (0..n).filter(|&j| j != i).collect();
    held.not_predicted = if others.len() < params.len() {
        Some(format!(
            "{} other {} cannot determine {} values",
            others.len(),
            if others.len() == 1 { "test" } else { "tests" },
            params.len()
        ))
    } else if !held.only_this_test_sees.is_empty() {
        Some(format!(
            "no other test sees {}",
            held.only_this_test_sees.join(", ")
        ))
    } else if let Some(which) = inseparable(sens, &others) {
        Some(format!(
            "the other tests do not tell {} apart",
            names(params, &which)
        ))
    } else {
        let others: Vec<arm::LoadCase> = others.iter().map(|&j| cases[j]).collect();
        match identify_arm_stiffness_until(a, params, &others, req.iterations, stop)
            .map_err(|e| format!("the fit without this test failed: {e}"))
            .and_then(|fit| {
                arm::model_load_case(&fit.arm, c).map_err(|e| {
                    format!("the values identified without this test do not solve it: {e}")
                })
            }) {
            Ok(p) => {
                held.predicted_mm = Some(p);
                None
            }
            Err(e) => Some(e),
        }
    };
    held
}
