//! The diagnosis' options and its report: the JSON shape of `paracal diagnose` and the
//! diagnose job.

use super::*;

#[derive(Debug, Clone, PartialEq)]
pub struct DiagnoseOptions {
    /// Cross-validation folds (by pose).
    pub folds: usize,
    pub max_effects: usize,
    pub bic_threshold: f64,
    pub p_threshold: f64,
    pub sign_threshold: f64,
    pub min_relative_gain: f64,
    /// Minimum [`StepEvidence::breadth`].
    pub min_breadth: f64,
    /// Significance of the unexplained-structure tests.
    pub unexplained_p: f64,
    /// CMM noise (mm per axis) when known; otherwise estimated from repeated cycles.
    pub cmm_noise_mm: Option<f64>,
    /// Restrict the candidates to these effect names (`transmission_phi1` covers all orders).
    pub only: Option<Vec<String>>,
    /// Encoder noise per joint (deg, standard deviation) when known; otherwise the model's
    /// (the PARAGRIP arm's Table 6-1), scaled when the repeated cycles refute it.
    pub encoder_noise_deg: Option<Vec<f64>>,
    pub seed: u64,
    /// The instrument setups of the samples (`obs.setup` indexes them), when there are two
    /// or more: the cross-validation then holds out whole setups, and each held-out setup's
    /// base frame is re-registered on its own rows before its error counts, so an effect is
    /// kept only when it predicts a setup it was not fitted on.
    pub setups: Option<Vec<String>>,
    /// Another campaign an effect must also improve (`diagnose --validate`).
    pub validation: Option<Validation>,
}

/// Another campaign of the same robot: an effect is kept only when the model with it,
/// fitted here, also lowers the error there. Measured elsewhere (`rebase`), only the base
/// frame is re-registered there (one frame per setup of that campaign); measured in the
/// same instrument setup (another region of the workspace, another day), the frames are
/// the ones fitted here and nothing is re-registered.
#[derive(Debug, Clone, PartialEq)]
pub struct Validation {
    /// What the report calls it (a file name, a campaign).
    pub name: String,
    /// Its identification samples, one group per setup. With `rebase` each sample has
    /// `obs.setup` 0 so that its frame is the model's base frame, re-registered on that group
    /// alone; without, `obs.setup` is the index of the same setup in the campaign diagnosed.
    pub setups: Vec<Vec<Sample>>,
    /// Whether each setup's base frame is re-registered on its own rows.
    pub rebase: bool,
}

/// The validation campaign's errors before and after the effects (`validation` in JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValidationReport {
    pub file: String,
    pub poses: usize,
    /// Whether its base frames were re-registered (`false`: measured in the setups
    /// diagnosed, their frames taken as fitted here).
    #[serde(default = "default_true")]
    pub rebased: bool,
    /// The geometric model fitted here, base frame re-registered there when `rebased`.
    pub before: ErrorStats,
    /// The same with the effects kept.
    pub after: ErrorStats,
}

impl Default for DiagnoseOptions {
    fn default() -> Self {
        DiagnoseOptions {
            folds: 5,
            max_effects: 6,
            bic_threshold: -10.0,
            p_threshold: 1e-4,
            sign_threshold: 0.2,
            min_relative_gain: 0.05,
            min_breadth: 0.15,
            unexplained_p: 1e-3,
            cmm_noise_mm: None,
            only: None,
            encoder_noise_deg: None,
            seed: 1,
            setups: None,
            validation: None,
        }
    }
}

/// Where a diagnosis' noise floor comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum NoiseFloorSource {
    /// Pure error of cycles of a pose that agree in every discrete covariate, residuals of
    /// the geometric model (no effect was added).
    #[serde(rename = "cycles")]
    Cycles,
    /// The same cycles, residuals of the model with the effects added; or the pure error
    /// pooled with the lack of fit of a model that leaves nothing unexplained (the
    /// identification poses' residuals then count too; `noise_source` gives both parts).
    #[serde(rename = "residual")]
    Residual,
    /// `--cmm-noise-mm` (`cmm_noise_mm` of the job).
    #[serde(rename = "option")]
    Option,
    /// The rows' own uncertainties (`sx_mm`..`sz_mm`, e.g. a laser tracker's per-point
    /// std), when every identification row has them and no pose repeats.
    #[serde(rename = "file std")]
    FileStd,
    /// No repeated cycles and no stated noise: the nearest-neighbour test decides on
    /// structure ([`crate::neighbours`]).
    #[serde(rename = "neighbours")]
    Neighbours,
    /// No repeated cycles and no stated noise: the noise floor is unknown.
    #[default]
    #[serde(rename = "unknown")]
    Unknown,
}

/// Where a diagnosis' encoder noise comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum EncoderNoiseSource {
    /// The model's own (the PARAGRIP arm: thesis Table 6-1; a serial robot: its robot
    /// file's `encoder_noise_deg`, else none).
    #[default]
    #[serde(rename = "model")]
    Model,
    /// `--encoder-noise-deg` (`encoder_noise_deg` of the job).
    #[serde(rename = "option")]
    Option,
    /// The model's, scaled to what the repeated cycles support, because they refuted it.
    #[serde(rename = "cycles")]
    Cycles,
}

impl DiagnoseReport {
    /// The encoder noise of the noise floor and where it comes from, in words: "0.0030,
    /// 0.0020, 0.0020 deg (the model's)", "none".
    pub fn encoder_noise_label(&self) -> String {
        if self.encoder_noise_deg.iter().all(|e| *e == 0.0) {
            return "none".into();
        }
        let deg: Vec<String> = self
            .encoder_noise_deg
            .iter()
            .map(|e| format!("{e:.4}"))
            .collect();
        let from = match self.encoder_noise_source {
            EncoderNoiseSource::Model => "the model's",
            EncoderNoiseSource::Option => "given",
            EncoderNoiseSource::Cycles => "the model's scaled down to what the cycles support",
        };
        format!("{} deg ({from})", deg.join(", "))
    }
}

/// Error blocks of one model state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct DiagnoseBlock {
    pub identification: ErrorStats,
    /// Cross-validated errors on the identification poses (each predicted by a fit without
    /// its fold).
    pub heldout: ErrorStats,
    pub reference: ReferenceAccuracy,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepEvidence {
    pub delta_bic: f64,
    pub p_value: f64,
    /// Sign test: poses (where the effect acts) that predict better held out.
    pub sign_p_value: f64,
    pub improved_poses: usize,
    pub active_poses: usize,
    pub heldout_gain: f64,
    /// Share of the held-out improvement left after dropping the 10 % of poses that gained
    /// most: near 1 for an effect that acts broadly, near 0 (or below) for one that fits a
    /// few poses.
    pub breadth: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    pub effect: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub orders: Option<Vec<u32>>,
    /// Parameters the step added.
    pub params: usize,
    pub heldout_rms_mm: f64,
    pub ident_rms_mm: f64,
    pub evidence: StepEvidence,
    /// Other configurations of the same effect (harmonic orders) that passed every test
    /// with at least 90 % of the chosen one's held-out gain: over a limited joint range
    /// neighbouring harmonics are nearly interchangeable, and this says so.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub alternatives: Vec<Alternative>,
    /// Another effect predicted the held-out poses as well, within the cross-validation's
    /// scatter: the data cannot tell the two apart here.
    #[serde(default)]
    pub ambiguous: bool,
    /// Those other effects, lowest held-out error first.
    #[serde(default)]
    pub rivals: Vec<Rival>,
    /// RMS error on the validation campaign with this step's effects (base frame
    /// re-registered unless measured in the same setup), mm (`--validate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation_rms_mm: Option<f64>,
    /// The effect added in the same step: neither passed the tests alone, the two together
    /// did (a pair step, `select::pair_step`); the evidence and errors are the pair's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub together_with: Option<String>,
    /// Kept because it leaves nothing unexplained, when it would not pass every test of a
    /// step by itself (`select::closing_singles`), and on every pair step.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub closes: bool,
    /// The effect this one took the place of after the forward selection: the model with
    /// it instead, no more parameters, fits better by the BIC and predicts the held-out
    /// poses better (`exchange.rs`); its evidence is against the model before the exchange.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replaces: Option<String>,
    /// The harmonic orders were chosen again after the selection and changed
    /// (`orders.rs`): from which, and what decided.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reordered: Option<Reorder>,
}

/// A transmission error's orders changed after the forward selection (`orders.rs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reorder {
    /// The orders the step had kept.
    pub from: Vec<u32>,
    pub decided_by: ReorderBy,
    /// BIC of the model with the new orders minus that with the old (negative: better).
    pub delta_bic: f64,
    /// Validation RMS error with the old and with the new orders, mm (`--validate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation_rms_mm: Option<[f64; 2]>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReorderBy {
    /// A BIC lower by more than the margin, and a lower held-out error.
    Bic,
    /// Within the BIC's margin either way: the validation campaign predicted better with
    /// the new orders, no worse held out.
    Validation,
}

impl Reorder {
    /// How the CLI and the run report say it (the dashboard's `reorderedLabel` in the same
    /// words): `order 1 at first; changed after the selection by the validation campaign,
    /// the BIC being within its margin (+0.6), validation 0.0539 -> 0.0526 mm`.
    pub fn label(&self) -> String {
        let from = self
            .from
            .iter()
            .map(|h| h.to_string())
            .collect::<Vec<_>>()
            .join("+");
        let what = if self.from.len() == 1 {
            "order"
        } else {
            "orders"
        };
        let validation = self.validation_rms_mm.map_or(String::new(), |[a, b]| {
            format!(", validation {a:.4} -> {b:.4} mm")
        });
        match self.decided_by {
            ReorderBy::Bic => format!(
                "{what} {from} at first; changed after the selection by the BIC ({:+.1}){validation}",
                self.delta_bic
            ),
            ReorderBy::Validation => format!(
                "{what} {from} at first; changed after the selection by the validation \
                 campaign, the BIC being within its margin ({:+.1}){validation}",
                self.delta_bic
            ),
        }
    }
}

/// An effect the step could not tell from the one it kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rival {
    pub effect: String,
    /// Its cross-validated RMS error, mm.
    pub heldout_rms_mm: f64,
    /// Whether it passed every acceptance test of the step itself; false also for a rival
    /// found by the swap check after the selection, which compares held-out errors only, and
    /// for one beside the effect kept (which passed, if at all, in an earlier step).
    pub passes: bool,
    /// A rival beside the effect kept rather than instead of it. It acts on a joint the kept
    /// effect moves, and either, added to the final model, it predicts the held-out poses
    /// better by less than the cross-validation's scatter, or it passed every test on its
    /// own in an earlier step and the effects kept have taken up what it explains. Either
    /// way the data cannot say whether it is there.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub alongside: bool,
}

impl Rival {
    /// How the text report, the CLI and the run report name it: `scale_phi1, beside it
    /// (0.0139 mm)`.
    pub fn label(&self) -> String {
        format!(
            "{}{} ({:.4} mm)",
            self.effect,
            if self.alongside { ", beside it" } else { "" },
            self.heldout_rms_mm
        )
    }
}

/// An effect, or one harmonic order of a transmission error, taken out after the forward
/// selection because a model without it (or with another effect in its place, with no
/// more parameters) fits better by the BIC and predicts the held-out poses better
/// (`exchange.rs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Exchange {
    pub removed: String,
    /// The harmonic orders taken out of a transmission error kept with others.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orders_removed: Option<Vec<u32>>,
    /// The effect that took its place, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub added: Option<String>,
    /// BIC of the model after the exchange less the model's before it (negative).
    pub delta_bic: f64,
    /// Cross-validated RMS error before and after, mm.
    pub heldout_rms_before_mm: f64,
    pub heldout_rms_after_mm: f64,
}

impl Exchange {
    /// How the CLI text and the reports say it: `transmission_phi4 taken out for
    /// scale_phi4 (BIC -12.3, held-out 0.0571 -> 0.0566 mm)`.
    pub fn label(&self) -> String {
        let what = match &self.orders_removed {
            Some(o) => format!(
                "order {} of {}",
                o.iter()
                    .map(|h| h.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                self.removed
            ),
            None => self.removed.clone(),
        };
        let with = match &self.added {
            Some(a) => format!(" for {a}"),
            None => String::new(),
        };
        format!(
            "{what} taken out{with} (BIC {:+.1}, held-out {:.4} -> {:.4} mm)",
            self.delta_bic, self.heldout_rms_before_mm, self.heldout_rms_after_mm
        )
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alternative {
    pub orders: Vec<u32>,
    pub heldout_gain: f64,
    pub delta_bic: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateReport {
    pub effect: String,
    pub applicable: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Best evidence seen for this candidate over the steps (lowest delta BIC).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub best_delta_bic: Option<f64>,
    /// The full evidence of its best cross-validated trial, when it got that far.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub evidence: Option<StepEvidence>,
    pub added: bool,
    /// It passed every test on this campaign in some step but did not lower the error on
    /// the validation campaign (`--validate`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub refused_by_validation: bool,
}

/// A pose whose residual the noise does not explain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseResidual {
    pub pose: String,
    /// Its held-out (cross-validated) error, RMS over its cycles, mm.
    pub residual_mm: f64,
    /// Of the deletion statistic: its residual against its own covariance after the fit
    /// (`deletion.rs`), Bonferroni-corrected against `unexplained_p`.
    pub p_value: f64,
}

/// Residuals against a candidate's regressor, for the dashboard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvidencePoint {
    pub pose: String,
    pub x: f64,
    /// Residual (measured - model) of the model before / after the diagnosis, projected on
    /// the direction in which the effect moves the TCP at this pose, mm.
    pub before_mm: f64,
    pub after_mm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvidenceSeries {
    pub effect: String,
    pub regressor: String,
    pub points: Vec<EvidencePoint>,
}

/// Result of `paracal diagnose --json` (and of the server's `diagnose` job).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnoseReport {
    pub model: String,
    pub arm: String,
    /// Expected RMS position error of a perfect model, mm (null when no cycles repeat).
    pub noise_floor_mm: Option<f64>,
    /// CMM noise per axis, mm, and where it came from: the floor the tests of the
    /// remaining structure judged against, pooled with the lack of fit of the model kept
    /// when those tests left nothing unexplained (`noise_source` then gives the part from
    /// the cycles too).
    pub cmm_noise_mm: Option<f64>,
    pub noise_source: String,
    /// Where the noise floor comes from, as a key (`noise_source` says it in words).
    #[serde(default)]
    pub noise_floor_source: NoiseFloorSource,
    /// The encoder noise per joint (deg, standard deviation) the noise tests carried
    /// through the joint Jacobian, and where it comes from.
    #[serde(default)]
    pub encoder_noise_deg: Vec<f64>,
    #[serde(default)]
    pub encoder_noise_source: EncoderNoiseSource,
    /// Whether neighbouring poses' held-out residuals agree ([`crate::neighbours`]); it
    /// decides `unexplained` when there is no noise floor.
    #[serde(default)]
    pub neighbour_test: Option<NeighbourTest>,
    /// How the held-out errors were made: `"pose"` folds, or `"setup"` (each setup held out
    /// in turn, its base frame re-registered on its own rows).
    #[serde(default)]
    pub folds_by: String,
    /// Number of folds.
    #[serde(default)]
    pub folds: usize,
    pub effects: Vec<String>,
    /// The effects with their configuration (harmonic orders, reference temperature).
    pub effect_specs: Vec<EffectSpec>,
    pub steps: Vec<Step>,
    /// Effects taken out or replaced after the forward selection, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub exchanges: Vec<Exchange>,
    pub candidates: Vec<CandidateReport>,
    pub unexplained: bool,
    pub unexplained_poses: Vec<PoseResidual>,
    /// p value of the overall chi-square test of the final residual against the noise floor.
    pub residual_p_value: Option<f64>,
    /// p value of the test that the repeated cycles do not creep with time under the model
    /// kept (each pose's straight line in time against its own cycles' scatter, the poses
    /// combined); absent without 8 or more timed cycles of a pose in one condition, or
    /// without a noise floor from the cycles. Below 1e-5 it makes `unexplained` true.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycle_trend_p_value: Option<f64>,
    /// p value of the test that the reference poses' deviations (the AP's vectors) are what
    /// the model kept gives through its parameters' uncertainty and the cycles' noise
    /// (chi-square, `diagnose/reference.rs`); absent without reference poses or a noise
    /// floor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_p_value: Option<f64>,
    /// The mean AP (mm) that a right model would give at these reference poses, from the
    /// same uncertainty and noise: the AP after to be read against it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expected_ap_mm: Option<f64>,
    pub nominal: DiagnoseBlock,
    pub before: DiagnoseBlock,
    pub after: DiagnoseBlock,
    pub parameters: Vec<ParameterReport>,
    pub evidence: Vec<EvidenceSeries>,
    /// The validation campaign's errors (`--validate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation: Option<ValidationReport>,
    pub warnings: Vec<String>,
    pub elapsed_ms: f64,
}

impl DiagnoseReport {
    /// The calibration file of the diagnosed model (`paracal diagnose --out`): the effects
    /// added, with their configuration, and every parameter; `base` is the model the diagnosis
    /// ran on, so that a custom robot travels with the file.
    pub fn calibration_file(&self, base: &dyn Model) -> crate::report::CalibrationFile {
        crate::report::CalibrationFile {
            model: self.model.clone(),
            level: Some(2),
            effects: self
                .effect_specs
                .iter()
                .cloned()
                .map(crate::report::EffectEntry::Spec)
                .collect(),
            effect_specs: vec![],
            parameters: self.parameters.clone(),
            robot: crate::report::custom_robot(base),
        }
    }
}

impl ValidationReport {
    /// How its frames were taken, as the reports say it.
    pub fn frames(&self) -> &'static str {
        if self.rebased {
            "base frame re-registered"
        } else {
            "same setup, base frame as fitted"
        }
    }
}

fn default_true() -> bool {
    true
}
