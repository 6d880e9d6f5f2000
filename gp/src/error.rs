//! Error types of the crate. Every error names the offending field or cause.

use thiserror::Error;

/// Everything that can go wrong when building, fitting, querying or loading a GP.
#[derive(Debug, Error)]
pub enum GpError {
    /// A length does not match what the model expects.
    #[error("dimension mismatch in `{field}`: expected {expected}, got {got}")]
    Dimension {
        /// The field or argument, e.g. `inputs[3]` or `query`.
        field: String,
        /// The expected length.
        expected: usize,
        /// The length found.
        got: usize,
    },
    /// A value is NaN or infinite.
    #[error("non-finite value in `{field}`: {value}")]
    NonFinite {
        /// The field, e.g. `targets[7]`.
        field: String,
        /// The value found.
        value: f64,
    },
    /// A hyperparameter (or other strictly positive quantity) is not positive.
    #[error("`{field}` must be positive, got {value}")]
    NonPositive {
        /// The field, e.g. `kernel.factors[1].length_scales[0]`.
        field: String,
        /// The value found.
        value: f64,
    },
    /// Any other invalid argument or setting.
    #[error("invalid `{field}`: {reason}")]
    Invalid {
        /// The field or setting.
        field: String,
        /// Why it is invalid.
        reason: String,
    },
    /// More points than the exact GP handles ([`MAX_EXACT_POINTS`]): refused before
    /// anything of size n² is allocated.
    #[error(
        "`{field}`: {n} points exceed the exact GP's limit of {max}: its covariance matrix alone needs n² doubles ({}), and every likelihood evaluation of a fit O(n³) ≈ {:.1e} flops, 30-70 evaluations per start; subsample to at most {max} points (a sparse GP is not implemented)",
        crate::bounded::human_bytes(gram_bytes(*n)),
        fit_flops_per_evaluation(*n)
    )]
    TooManyPoints {
        /// The data set, window or capacity.
        field: String,
        /// Points asked for.
        n: usize,
        /// [`MAX_EXACT_POINTS`].
        max: usize,
    },
    /// The training set is empty.
    #[error("the training set is empty")]
    EmptyData,
    /// The covariance matrix is not positive definite even with the largest jitter.
    #[error(
        "covariance matrix not positive definite (n = {n}) even with jitter {jitter:e} on the diagonal"
    )]
    NotPositiveDefinite {
        /// Number of training points.
        n: usize,
        /// The largest jitter tried.
        jitter: f64,
    },
    /// No restart of the hyperparameter optimisation produced a finite likelihood.
    #[error("hyperparameter fit failed: {0}")]
    FitFailed(String),
    /// A model file is not valid JSON or not of the expected schema. The message carries
    /// serde's (the field, line and column), so it is no source as well: printed once.
    #[error("model file: {0}")]
    Json(serde_json::Error),
    /// Writing a model file failed.
    #[error("model file I/O")]
    Io(#[from] std::io::Error),
    /// Reading a model file failed, or it is larger than its limit (the message names the
    /// file and the cause; no source, so it is printed once).
    #[error("{0}")]
    Read(crate::bounded::ReadError),
}

impl From<crate::bounded::ReadError> for GpError {
    fn from(e: crate::bounded::ReadError) -> Self {
        GpError::Read(e)
    }
}

/// The largest training set, online window or reserved capacity of the exact GP. Its
/// covariance matrix takes `8 n²` bytes (32 MB at this limit), and a fit costs O(n³) per
/// likelihood evaluation. Measured with `train-gp --restarts 0` (test profile, opt-level 2,
/// one thread, on a 2-core machine under a load of ~11): 29.6 ms per evaluation at n = 250,
/// 152 ms at 500, 518 ms at 1000, 8.7 s at 2000 (66 evaluations, 574 s, 320 MB peak); the
/// default fit (9 starts) is minutes at 1000 and over an hour at 2000 there, so beyond
/// 2000 points subsample (docs/DECISIONS.md, "Pad safety and sizes").
pub const MAX_EXACT_POINTS: usize = 2000;

/// Bytes of the `n × n` covariance matrix of doubles, `8 n²` (saturating).
#[must_use]
pub fn gram_bytes(n: usize) -> u128 {
    8 * (n as u128) * (n as u128)
}

/// Flops of one likelihood-and-gradient evaluation of a fit: Cholesky `n³/3` and the
/// inverse `K⁻¹` for the gradient's trace, `n³` (the O(n²) terms left out).
#[must_use]
pub fn fit_flops_per_evaluation(n: usize) -> f64 {
    let n = n as f64;
    n * n * n * (1.0 / 3.0 + 1.0)
}

/// Checks that an exact GP of `n` points is within [`MAX_EXACT_POINTS`].
///
/// ```
/// use dmpc_gp::{GpError, check_exact_size};
/// assert!(check_exact_size("data", 2000).is_ok());
/// let e = check_exact_size("data", 100_000).unwrap_err();
/// assert!(matches!(e, GpError::TooManyPoints { n: 100_000, max: 2000, .. }));
/// assert!(e.to_string().contains("80.0 GB"));
/// ```
///
/// # Errors
/// [`GpError::TooManyPoints`] naming `field`.
pub fn check_exact_size(field: &str, n: usize) -> Result<()> {
    if n > MAX_EXACT_POINTS {
        return Err(GpError::TooManyPoints {
            field: field.to_owned(),
            n,
            max: MAX_EXACT_POINTS,
        });
    }
    Ok(())
}

/// Shorthand for `Result<T, GpError>`.
pub type Result<T> = std::result::Result<T, GpError>;

/// Checks that every entry of `values` is finite, naming `field[i]` otherwise.
pub(crate) fn check_finite(field: &str, values: &[f64]) -> Result<()> {
    for (i, &v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(GpError::NonFinite {
                field: format!("{field}[{i}]"),
                value: v,
            });
        }
    }
    Ok(())
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn check_positive(field: &str, value: f64) -> Result<()> {
    if !value.is_finite() {
        Err(GpError::NonFinite {
            field: field.to_owned(),
            value,
        })
    } else if value <= 0.0 {
        Err(GpError::NonPositive {
            field: field.to_owned(),
            value,
        })
    } else {
        Ok(())
    }
}

impl From<serde_json::Error> for GpError {
    fn from(e: serde_json::Error) -> Self {
        GpError::Json(e)
    }
}
