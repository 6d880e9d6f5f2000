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
    /// A model file is not valid JSON or not of the expected schema.
    #[error("model file: not valid JSON or not a model")]
    Json(#[from] serde_json::Error),
    /// Reading or writing a model file failed.
    #[error("model file I/O")]
    Io(#[from] std::io::Error),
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
