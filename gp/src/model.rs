//! The JSON model file: kernel (with its hyperparameters), noise variance, prior mean,
//! training inputs and targets, and the input period. Loading validates every field
//! and re-factorises.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result, check_finite, check_positive};
use crate::gp::{Dataset, GaussianProcess, InputPeriod, PriorMean, validate_period};
use crate::kernel::Kernel;

/// Schema version written to and required in [`ModelFile::version`].
pub const MODEL_FILE_VERSION: u32 = 1;

/// The largest model file read, bytes: 16 MB. The largest legitimate model, the tilt map
/// at [`MAX_EXACT_POINTS`](crate::MAX_EXACT_POINTS) = 2000 three-dimensional points, is
/// 0.24 MB of pretty JSON (`train-gp --points 2000` wrote 235,397 bytes), so this leaves
/// room for 60 times that (or inputs of 100 dimensions) and stops a stream such as
/// `/dev/zero` after 16 MB.
pub const MAX_MODEL_FILE_BYTES: u64 = 16_000_000;

/// A GP model as stored on disk.
///
/// ```json
/// { "version": 1,
///   "kernel": { "type": "product", "factors": [
///       { "type": "constant", "value": 0.1 },
///       { "type": "squared_exponential", "length_scales": [0.3, 0.5, 0.2] } ] },
///   "noise_variance": 1e-4,
///   "prior_mean": { "type": "data_mean" },
///   "input_period": { "dim": 2, "period": 2.0 },
///   "inputs": [[0.1, -0.2, 0.5], ...],
///   "targets": [0.03, ...] }
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelFile {
    /// Schema version ([`MODEL_FILE_VERSION`]).
    pub version: u32,
    /// The kernel; its hyperparameters are its fields.
    pub kernel: Kernel,
    /// The noise variance σ_ω².
    pub noise_variance: f64,
    /// The prior mean (its value is re-derived from the data on load).
    pub prior_mean: PriorMean,
    /// The input period (`t_w = t mod T_w`), if the GP wraps an input.
    #[serde(default)]
    pub input_period: Option<InputPeriod>,
    /// Training inputs, one row per target.
    pub inputs: Vec<Vec<f64>>,
    /// Training targets.
    pub targets: Vec<f64>,
}

impl ModelFile {
    /// The model file of a GP.
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, Kernel, ModelFile};
    /// let data = Dataset::new(&[vec![0.0, 0.0], vec![1.0, 0.5]], &[0.3, 0.1]).unwrap();
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0, 1.0]), data).build().unwrap();
    /// let text = ModelFile::from_gp(&gp).to_json().unwrap();
    /// let back = ModelFile::from_json(&text).unwrap().into_gp().unwrap();
    /// assert!((back.log_marginal_likelihood() - gp.log_marginal_likelihood()).abs() < 1e-12);
    /// ```
    #[must_use]
    pub fn from_gp(gp: &GaussianProcess) -> Self {
        Self {
            version: MODEL_FILE_VERSION,
            kernel: gp.kernel.clone(),
            noise_variance: gp.noise_variance,
            prior_mean: gp.prior_mean,
            input_period: gp.input_period,
            inputs: gp
                .inputs
                .chunks_exact(gp.input_dim)
                .map(<[f64]>::to_vec)
                .collect(),
            targets: gp.targets.clone(),
        }
    }

    /// Checks every field: version, input and target dimensions, finite values,
    /// positive hyperparameters (errors name the field, e.g.
    /// `kernel.factors[1].length_scales[0]` or `inputs[4][2]`).
    ///
    /// # Errors
    /// [`GpError::Invalid`], [`GpError::Dimension`], [`GpError::NonFinite`],
    /// [`GpError::NonPositive`], [`GpError::EmptyData`].
    pub fn validate(&self) -> Result<()> {
        if self.version != MODEL_FILE_VERSION {
            return Err(GpError::Invalid {
                field: "version".into(),
                reason: format!(
                    "unsupported model file version {} (expected {MODEL_FILE_VERSION})",
                    self.version
                ),
            });
        }
        let first = self.inputs.first().ok_or(GpError::EmptyData)?;
        let d = first.len();
        if d == 0 {
            return Err(GpError::Invalid {
                field: "inputs[0]".into(),
                reason: "inputs must have at least one dimension".into(),
            });
        }
        if self.targets.len() != self.inputs.len() {
            return Err(GpError::Dimension {
                field: "targets".into(),
                expected: self.inputs.len(),
                got: self.targets.len(),
            });
        }
        for (i, row) in self.inputs.iter().enumerate() {
            if row.len() != d {
                return Err(GpError::Dimension {
                    field: format!("inputs[{i}]"),
                    expected: d,
                    got: row.len(),
                });
            }
            check_finite(&format!("inputs[{i}]"), row)?;
        }
        check_finite("targets", &self.targets)?;
        self.kernel.validate(d, "kernel")?;
        check_positive("noise_variance", self.noise_variance)?;
        if let PriorMean::Constant { value } = self.prior_mean {
            check_finite("prior_mean.value", &[value])?;
        }
        validate_period(self.input_period, d)
    }

    /// Validates and conditions the GP (re-factorising `K`).
    ///
    /// # Errors
    /// As [`ModelFile::validate`], and [`GpError::NotPositiveDefinite`].
    pub fn into_gp(self) -> Result<GaussianProcess> {
        self.validate()?;
        let data = Dataset::new(&self.inputs, &self.targets)?;
        GaussianProcess::builder(self.kernel, data)
            .noise_variance(self.noise_variance)
            .prior_mean(self.prior_mean)
            .input_period(self.input_period)
            .build()
    }

    /// Pretty JSON text.
    ///
    /// # Errors
    /// [`GpError::Json`] (only for non-finite numbers, which a built GP never has).
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(self)?)
    }

    /// Parses JSON text (without validating; see [`ModelFile::into_gp`]).
    ///
    /// # Errors
    /// [`GpError::Json`] with the line and column of a syntax or schema error.
    pub fn from_json(text: &str) -> Result<Self> {
        Ok(serde_json::from_str(text)?)
    }
}

impl GaussianProcess {
    /// Writes the model file to `path`.
    ///
    /// # Errors
    /// [`GpError::Io`] or [`GpError::Json`].
    pub fn save_json(&self, path: impl AsRef<Path>) -> Result<()> {
        std::fs::write(path, ModelFile::from_gp(self).to_json()?)?;
        Ok(())
    }

    /// Reads (at most [`MAX_MODEL_FILE_BYTES`]), validates and re-factorises a model file.
    ///
    /// # Errors
    /// [`GpError::Read`], [`GpError::Json`] and the errors of [`ModelFile::into_gp`].
    pub fn load_json(path: impl AsRef<Path>) -> Result<Self> {
        let text = crate::bounded::read_text_bounded(path, MAX_MODEL_FILE_BYTES, "GP model file")?;
        ModelFile::from_json(&text)?.into_gp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_model_file_whose_kernel_is_a_sum_of_10000_terms_is_refused_before_conditioning() {
        let term = r#"{ "type": "squared_exponential", "length_scales": [0.5] }"#;
        let terms = vec![term; 10_000].join(",");
        let text = format!(
            r#"{{ "version": 1, "kernel": {{ "type": "sum", "terms": [{terms}] }},
                "noise_variance": 1e-4, "prior_mean": {{ "type": "data_mean" }},
                "inputs": [[0.0], [0.5], [1.0]], "targets": [0.1, 0.2, 0.3] }}"#
        );
        let e = ModelFile::from_json(&text).unwrap().into_gp().unwrap_err();
        assert!(
            e.to_string().starts_with(
                "invalid `kernel`: 10001 nodes (leaves, sums and products) exceed the limit of 32"
            ),
            "{e}"
        );
    }

    #[test]
    fn an_endless_model_file_is_refused_at_its_limit() {
        let e = GaussianProcess::load_json("/dev/zero").unwrap_err();
        assert_eq!(
            e.to_string(),
            "the GP model file /dev/zero is larger than the limit of 16.0 MB (16000000 bytes) for this kind of file; reading stopped there (is it the right file?)"
        );
    }
}
