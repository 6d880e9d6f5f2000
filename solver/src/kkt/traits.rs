//! The factorisation trait every KKT backend implements, its result and error types, and
//! the pivot regularisation the hand-written backends share. A leaf of the `kkt` module:
//! the backends import it, and the dispatcher ([`super::KktBackend`]) imports the backends.

use thiserror::Error;

use super::assembly::KktParts;

/// Result of a numeric factorisation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FactorInfo {
    /// Primal pivots whose value or sign had to be replaced by dynamic regularisation
    /// (with sign hints); tiny pivots replaced with their own sign (without).
    pub dynamic_reg_count: usize,
    /// Number of negative pivots of `D`, when the backend can tell (the inertia: a KKT
    /// matrix whose QP is convex on the constraint null space has exactly `n_dual`).
    pub negative_pivots: Option<usize>,
}

/// A factorisation failure.
#[derive(Debug, Clone, Error, PartialEq, Eq)]
pub enum FactorError {
    /// An exactly zero pivot was met.
    #[error("zero pivot at KKT row {index}")]
    ZeroPivot {
        /// KKT row.
        index: usize,
    },
    /// The symbolic analysis failed.
    #[error("symbolic analysis failed: {0}")]
    Symbolic(String),
}

/// A factorisation of a KKT matrix with a fixed pattern.
pub trait KktFactor {
    /// Factorises the matrix whose lower-triangle values (in the pattern's order) are `values`.
    ///
    /// # Errors
    /// [`FactorError::ZeroPivot`] when the factorisation breaks down.
    ///
    /// With `sign_hints`, a pivot of the wrong sign (primal +, dual −) or smaller than the
    /// threshold is replaced by `±δ` (robust for quasi-definite matrices). Without, only
    /// tiny pivots are replaced, keeping their sign, so that the inertia can be read.
    fn factor(&mut self, values: &[f64], sign_hints: bool) -> Result<FactorInfo, FactorError>;

    /// Factorises the matrix given by its pieces, like [`Self::factor`]. The default
    /// assembles the values into `values` (the pattern's order) and calls
    /// [`Self::factor`]; a structure-exploiting backend reads the pieces directly.
    ///
    /// # Errors
    /// As [`Self::factor`].
    fn factor_parts(
        &mut self,
        parts: &KktParts<'_>,
        values: &mut [f64],
        sign_hints: bool,
    ) -> Result<FactorInfo, FactorError> {
        parts
            .pattern
            .fill(parts.layout, parts.hc, parts.evals, parts.diag, values);
        self.factor(values, sign_hints)
    }

    /// Overwrites `rhs` with `K⁻¹ rhs` using the last factorisation.
    fn solve(&mut self, rhs: &mut [f64]);
}

/// The dynamic regularisation shared by the backends: with sign hints a pivot of the
/// wrong sign or below `eps` becomes `±delta` (primal ones are counted); without, only an
/// exact zero is replaced, by `±delta` with the unknown's sign.
pub(crate) fn regularise_pivot(
    d: f64,
    sign: i8,
    hints: bool,
    delta: f64,
    eps: f64,
    info: &mut FactorInfo,
) -> f64 {
    if hints {
        if sign > 0 && d <= eps {
            info.dynamic_reg_count += 1;
            return delta;
        }
        if sign < 0 && d >= -eps {
            return -delta;
        }
    } else if d == 0.0 {
        return if sign < 0 { -delta } else { delta };
    }
    d
}
