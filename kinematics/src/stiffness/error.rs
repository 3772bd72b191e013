//! The errors of the stiffness engine: an inconsistent structure, a mechanism the load
//! excites (with its free motion), an ill-conditioned system (thesis 5.2.3).

/// Errors of a stiffness solve.
#[derive(Debug, Clone, PartialEq)]
pub enum StiffnessError {
    /// The structure is inconsistent (bad node index, bad element data).
    Invalid(String),
    /// The structure has a free motion that the load excites: a mechanism, not solvable.
    /// `motion` lists the largest components of the free motion (node, DOF, relative size).
    Mechanism {
        message: String,
        motion: Vec<(String, &'static str, f64)>,
    },
    /// The linear system is too ill-conditioned for a trustworthy result (thesis 5.2.3).
    IllConditioned { residual: f64 },
}

impl std::fmt::Display for StiffnessError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StiffnessError::Invalid(m) => write!(f, "invalid structure: {m}"),
            StiffnessError::Mechanism { message, motion } => {
                write!(f, "mechanism: {message}")?;
                if !motion.is_empty() {
                    let parts: Vec<String> = motion
                        .iter()
                        .map(|(n, d, a)| format!("{n}.{d} {a:.3}"))
                        .collect();
                    write!(f, "; free motion: {}", parts.join(", "))?;
                }
                Ok(())
            }
            StiffnessError::IllConditioned { residual } if !residual.is_finite() => write!(
                f,
                "the solution is not finite (relative residual {residual}): the loads are too \
                 large for double precision, or the structure is singular"
            ),
            StiffnessError::IllConditioned { residual } => write!(
                f,
                "ill-conditioned system (relative residual {residual:.2e}): the structure is \
                 close to singular (for an arm: the pose is too close to a singularity)"
            ),
        }
    }
}

impl std::error::Error for StiffnessError {}
