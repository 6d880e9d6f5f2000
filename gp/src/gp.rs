//! The exact GP: training data, prior mean, Cholesky conditioning and the log
//! marginal likelihood with its analytic gradient.

use faer::Mat;
use faer::linalg::solvers::DenseSolveCore;
use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result, check_exact_size, check_finite, check_positive};
use crate::kernel::{Kernel, Node};
use crate::linalg::{Cholesky, JitterSettings};

/// `ln(2π)`.
const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Training inputs (row-major, `n × input_dim`) and targets.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    input_dim: usize,
    inputs: Vec<f64>,
    targets: Vec<f64>,
}

impl Dataset {
    /// Builds a data set from one input row per target.
    ///
    /// ```
    /// let data = dmpc_gp::Dataset::new(&[vec![0.0, 1.0], vec![1.0, 0.5]], &[0.3, 0.1]).unwrap();
    /// assert_eq!((data.len(), data.input_dim()), (2, 2));
    /// ```
    ///
    /// # Errors
    /// [`GpError::EmptyData`], [`GpError::Dimension`] (`inputs[i]`, `targets`) or
    /// [`GpError::NonFinite`] (`inputs[i][j]`, `targets[i]`).
    pub fn new(inputs: &[Vec<f64>], targets: &[f64]) -> Result<Self> {
        let first = inputs.first().ok_or(GpError::EmptyData)?;
        let d = first.len();
        let mut flat = Vec::with_capacity(inputs.len() * d);
        for (i, row) in inputs.iter().enumerate() {
            if row.len() != d {
                return Err(GpError::Dimension {
                    field: format!("inputs[{i}]"),
                    expected: d,
                    got: row.len(),
                });
            }
            flat.extend_from_slice(row);
        }
        Self::from_flat(d, flat, targets.to_vec())
    }

    /// Builds a data set from row-major inputs (`inputs.len() == targets.len() · input_dim`).
    ///
    /// ```
    /// let data = dmpc_gp::Dataset::from_flat(2, vec![0.0, 1.0, 1.0, 0.5], vec![0.3, 0.1]).unwrap();
    /// assert_eq!(data.input(1), &[1.0, 0.5]);
    /// ```
    ///
    /// # Errors
    /// As [`Dataset::new`]; `input_dim == 0` is [`GpError::Invalid`].
    pub fn from_flat(input_dim: usize, inputs: Vec<f64>, targets: Vec<f64>) -> Result<Self> {
        if input_dim == 0 {
            return Err(GpError::Invalid {
                field: "input_dim".into(),
                reason: "must be at least 1".into(),
            });
        }
        if targets.is_empty() {
            return Err(GpError::EmptyData);
        }
        if inputs.len() != targets.len() * input_dim {
            return Err(GpError::Dimension {
                field: "inputs".into(),
                expected: targets.len() * input_dim,
                got: inputs.len(),
            });
        }
        for (i, row) in inputs.chunks_exact(input_dim).enumerate() {
            check_finite(&format!("inputs[{i}]"), row)?;
        }
        check_finite("targets", &targets)?;
        Ok(Self {
            input_dim,
            inputs,
            targets,
        })
    }

    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// `n` of the points drawn uniformly without replacement (a partial Fisher-Yates
    /// shuffle on a ChaCha8 stream seeded with `seed`), kept in their original order; all
    /// of them if `n ≥ len()`.
    ///
    /// ```
    /// let data = dmpc_gp::Dataset::from_flat(1, (0..10).map(f64::from).collect(),
    ///     (0..10).map(f64::from).collect()).unwrap();
    /// let sub = data.subsample(4, 7).unwrap();
    /// assert_eq!(sub.len(), 4);
    /// assert_eq!(sub.inputs(), sub.targets()); // rows stay whole
    /// assert_eq!(sub, data.subsample(4, 7).unwrap()); // seeded
    /// ```
    ///
    /// # Errors
    /// [`GpError::Invalid`] for `n == 0`.
    pub fn subsample(&self, n: usize, seed: u64) -> Result<Self> {
        use rand::{RngExt, SeedableRng};
        if n == 0 {
            return Err(GpError::Invalid {
                field: "subsample".into(),
                reason: "must keep at least 1 point".into(),
            });
        }
        let len = self.len();
        if n >= len {
            return Ok(self.clone());
        }
        let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(seed);
        let mut idx: Vec<usize> = (0..len).collect();
        for i in 0..n {
            let j = rng.random_range(i..len);
            idx.swap(i, j);
        }
        let mut keep = idx[..n].to_vec();
        keep.sort_unstable();
        let d = self.input_dim;
        let mut inputs = Vec::with_capacity(n * d);
        for &i in &keep {
            inputs.extend_from_slice(self.input(i));
        }
        Ok(Self {
            input_dim: d,
            inputs,
            targets: keep.iter().map(|&i| self.targets[i]).collect(),
        })
    }

    /// Always false (a data set has at least one point).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// Input dimension.
    #[must_use]
    pub fn input_dim(&self) -> usize {
        self.input_dim
    }

    /// Input `i` (panics if `i >= len()`, like slice indexing).
    #[must_use]
    pub fn input(&self, i: usize) -> &[f64] {
        &self.inputs[i * self.input_dim..(i + 1) * self.input_dim]
    }

    /// Row-major inputs.
    #[must_use]
    pub fn inputs(&self) -> &[f64] {
        &self.inputs
    }

    /// Targets.
    #[must_use]
    pub fn targets(&self) -> &[f64] {
        &self.targets
    }
}

/// The GP's prior mean `m`: the posterior is taken of `y − m`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum PriorMean {
    /// `m = 0` (the paper).
    Zero,
    /// `m = mean(y)` (the recommended default: away from the data the GP predicts
    /// the average tilt, not no tilt).
    DataMean,
    /// A given constant.
    Constant {
        /// The constant.
        value: f64,
    },
    /// A fitted constant: the generalised-least-squares estimate
    /// `m̂ = 1ᵀK⁻¹y / 1ᵀK⁻¹1`, which maximises the marginal likelihood over `m` for
    /// the current hyperparameters (it is re-estimated whenever the GP is
    /// re-conditioned, and plugged in as if known).
    FittedConstant,
}

/// Wraps input dimension `dim` into `[0, period)` before every evaluation (MODEL.md §4:
/// `t_w = t mod T_w`). Leave it out when the kernel is periodic in that input.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputPeriod {
    /// The wrapped input dimension.
    pub dim: usize,
    /// The period (> 0).
    pub period: f64,
}

/// An exact GP regression model conditioned on its training data.
///
/// With `K = k(X, X) + σ_ω² I` (plus jitter if needed), `K = L Lᵀ` and
/// `α = K⁻¹ (y − m)`:
///
/// * posterior mean `μ(a) = m + k(a, X) α`,
/// * latent posterior variance `σ²(a) = k(a, a) − k(a, X) K⁻¹ k(X, a)`,
/// * log marginal likelihood `log p(y) = −½ (y − m)ᵀ α − Σ log L_ii − (n/2) log 2π`.
#[derive(Clone, Debug)]
pub struct GaussianProcess {
    pub(crate) kernel: Kernel,
    pub(crate) node: Node,
    /// `node` with product constants folded, for predictions.
    pub(crate) fast: Node,
    pub(crate) noise_variance: f64,
    pub(crate) prior_mean: PriorMean,
    pub(crate) mean_value: f64,
    pub(crate) input_dim: usize,
    pub(crate) inputs: Vec<f64>,
    pub(crate) targets: Vec<f64>,
    pub(crate) input_period: Option<InputPeriod>,
    pub(crate) jitter_settings: JitterSettings,
    pub(crate) jitter: f64,
    pub(crate) chol: Cholesky,
    pub(crate) alpha: Vec<f64>,
    pub(crate) lml: f64,
}

/// Builder of a [`GaussianProcess`] (defaults: noise variance 1e-6, prior mean
/// [`PriorMean::DataMean`], no input period, default jitter).
#[derive(Clone, Debug)]
pub struct GpBuilder {
    pub(crate) kernel: Kernel,
    pub(crate) data: Dataset,
    pub(crate) noise_variance: f64,
    pub(crate) prior_mean: PriorMean,
    pub(crate) input_period: Option<InputPeriod>,
    pub(crate) jitter: JitterSettings,
    pub(crate) capacity: usize,
}

impl GpBuilder {
    /// The noise variance σ_ω² (> 0).
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, Kernel};
    /// let data = Dataset::new(&[vec![0.0], vec![1.0]], &[0.0, 1.0]).unwrap();
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0]), data)
    ///     .noise_variance(1e-4).build().unwrap();
    /// assert!((gp.noise_variance() - 1e-4).abs() < 1e-18);
    /// ```
    #[must_use]
    pub fn noise_variance(mut self, noise_variance: f64) -> Self {
        self.noise_variance = noise_variance;
        self
    }

    /// The prior mean.
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, Kernel, PriorMean};
    /// let data = Dataset::new(&[vec![0.0], vec![1.0]], &[0.0, 1.0]).unwrap();
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0]), data)
    ///     .prior_mean(PriorMean::Zero).build().unwrap();
    /// assert_eq!(gp.prior_mean_value(), 0.0);
    /// ```
    #[must_use]
    pub fn prior_mean(mut self, prior_mean: PriorMean) -> Self {
        self.prior_mean = prior_mean;
        self
    }

    /// Wrap input `dim` into `[0, period)` (e.g. `t_w = t mod T_w`).
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, InputPeriod, Kernel};
    /// let data = Dataset::new(&[vec![0.0], vec![1.0]], &[0.0, 1.0]).unwrap();
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0]), data)
    ///     .input_period(Some(InputPeriod { dim: 0, period: 2.0 })).build().unwrap();
    /// assert!(gp.input_period().is_some());
    /// ```
    #[must_use]
    pub fn input_period(mut self, input_period: Option<InputPeriod>) -> Self {
        self.input_period = input_period;
        self
    }

    /// Jitter escalation settings.
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, JitterSettings, Kernel};
    /// let data = Dataset::new(&[vec![0.0], vec![0.0]], &[1.0, 1.0]).unwrap();
    /// // Two identical points and no noise: singular, rescued by jitter.
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0]), data)
    ///     .noise_variance(1e-300).jitter(JitterSettings::default()).build().unwrap();
    /// assert!(gp.jitter() > 0.0);
    /// ```
    #[must_use]
    pub fn jitter(mut self, jitter: JitterSettings) -> Self {
        self.jitter = jitter;
        self
    }

    /// Storage to reserve for this many training points (the online window's size).
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, Kernel};
    /// let data = Dataset::new(&[vec![0.0]], &[1.0]).unwrap();
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0]), data).capacity(200).build();
    /// assert!(gp.is_ok());
    /// ```
    #[must_use]
    pub fn capacity(mut self, capacity: usize) -> Self {
        self.capacity = capacity;
        self
    }

    /// Validates everything and conditions the GP on the data.
    ///
    /// # Errors
    /// [`GpError::TooManyPoints`] for more data or capacity than
    /// [`MAX_EXACT_POINTS`](crate::MAX_EXACT_POINTS); kernel validation errors (naming
    /// `kernel....`), `noise_variance`, `input_period` and `jitter` errors, and
    /// [`GpError::NotPositiveDefinite`].
    pub fn build(self) -> Result<GaussianProcess> {
        GaussianProcess::condition(self)
    }
}

impl GaussianProcess {
    /// Starts building a GP with `kernel` on `data`.
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, Kernel};
    /// let data = Dataset::new(&[vec![0.0], vec![0.5], vec![1.0]], &[0.0, 0.4, 0.8]).unwrap();
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[0.5]), data).build().unwrap();
    /// assert_eq!(gp.len(), 3);
    /// ```
    #[must_use]
    pub fn builder(kernel: Kernel, data: Dataset) -> GpBuilder {
        GpBuilder {
            kernel,
            data,
            noise_variance: 1e-6,
            prior_mean: PriorMean::DataMean,
            input_period: None,
            jitter: JitterSettings::default(),
            capacity: 0,
        }
    }

    fn condition(b: GpBuilder) -> Result<Self> {
        check_exact_size("data", b.data.len())?;
        check_exact_size("capacity", b.capacity)?;
        let d = b.data.input_dim;
        let node = b.kernel.compile(d)?;
        check_positive("noise_variance", b.noise_variance)?;
        validate_period(b.input_period, d)?;
        b.jitter.validate()?;
        if let PriorMean::Constant { value } = b.prior_mean {
            check_finite("prior_mean.value", &[value])?;
        }
        let mut inputs = b.data.inputs;
        if let Some(p) = b.input_period {
            for row in inputs.chunks_exact_mut(d) {
                row[p.dim] = row[p.dim].rem_euclid(p.period);
            }
        }
        let cond = Conditioned::new(
            &node,
            b.noise_variance,
            b.prior_mean,
            &inputs,
            &b.data.targets,
            d,
            &b.jitter,
            b.capacity,
        )?;
        Ok(Self {
            kernel: b.kernel,
            fast: node.simplified(),
            node,
            noise_variance: b.noise_variance,
            prior_mean: b.prior_mean,
            mean_value: cond.mean_value,
            input_dim: d,
            inputs,
            targets: b.data.targets,
            input_period: b.input_period,
            jitter_settings: b.jitter,
            jitter: cond.jitter,
            chol: cond.chol,
            alpha: cond.alpha,
            lml: cond.lml,
        })
    }

    /// Number of training points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// Always false (a GP has at least one training point).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    /// Input dimension.
    #[must_use]
    pub fn input_dim(&self) -> usize {
        self.input_dim
    }

    /// The kernel.
    #[must_use]
    pub fn kernel(&self) -> &Kernel {
        &self.kernel
    }

    /// The noise variance σ_ω².
    #[must_use]
    pub fn noise_variance(&self) -> f64 {
        self.noise_variance
    }

    /// The prior-mean policy.
    #[must_use]
    pub fn prior_mean(&self) -> PriorMean {
        self.prior_mean
    }

    /// The prior mean's value `m` in use.
    #[must_use]
    pub fn prior_mean_value(&self) -> f64 {
        self.mean_value
    }

    /// The input period, if any.
    #[must_use]
    pub fn input_period(&self) -> Option<InputPeriod> {
        self.input_period
    }

    /// The absolute jitter added to the diagonal of `K` (0 if none was needed).
    #[must_use]
    pub fn jitter(&self) -> f64 {
        self.jitter
    }

    /// The training inputs (row-major; wrapped if an input period is set).
    #[must_use]
    pub fn inputs(&self) -> &[f64] {
        &self.inputs
    }

    /// The training targets.
    #[must_use]
    pub fn targets(&self) -> &[f64] {
        &self.targets
    }

    /// `α = K⁻¹ (y − m)`.
    #[must_use]
    pub fn alpha(&self) -> &[f64] {
        &self.alpha
    }

    /// The log marginal likelihood `log p(y | X, θ)` at the current hyperparameters.
    #[must_use]
    pub fn log_marginal_likelihood(&self) -> f64 {
        self.lml
    }

    /// Names of the hyperparameters in optimiser order: the kernel's (tree order), then
    /// `noise_variance`.
    #[must_use]
    pub fn hyperparameter_names(&self) -> Vec<String> {
        let mut v = self.kernel.hyperparameter_names();
        v.push("noise_variance".into());
        v
    }

    /// The log-hyperparameters `θ = log [kernel hyperparameters..., σ_ω²]`.
    #[must_use]
    pub fn log_hyperparameters(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self
            .kernel
            .hyperparameters()
            .iter()
            .map(|x| x.ln())
            .collect();
        v.push(self.noise_variance.ln());
        v
    }

    /// The log marginal likelihood and its gradient with respect to the
    /// log-hyperparameters at the current hyperparameters (see
    /// [`log_marginal_likelihood_at`] for the formula).
    ///
    /// # Errors
    /// [`GpError::NotPositiveDefinite`] (cannot happen for a built GP unless the
    /// jitter settings changed).
    pub fn log_marginal_likelihood_gradient(&self) -> Result<(f64, Vec<f64>)> {
        let data = Dataset {
            input_dim: self.input_dim,
            inputs: self.inputs.clone(),
            targets: self.targets.clone(),
        };
        log_marginal_likelihood_at(
            &self.kernel,
            self.noise_variance,
            self.prior_mean,
            &data,
            &self.jitter_settings,
        )
    }

    /// The training input `i` (wrapped).
    pub(crate) fn x(&self, i: usize) -> &[f64] {
        &self.inputs[i * self.input_dim..(i + 1) * self.input_dim]
    }

    /// Re-computes the prior mean value, `α` and the log marginal likelihood from the
    /// current factor (O(n²)).
    pub(crate) fn recondition_from_factor(&mut self, scratch: &mut Vec<f64>) {
        let n = self.len();
        self.mean_value = resolve_mean(
            self.prior_mean,
            &self.chol,
            &self.targets,
            scratch,
            &mut self.alpha,
        );
        self.alpha.clear();
        self.alpha
            .extend(self.targets.iter().map(|y| y - self.mean_value));
        self.chol.solve_lower(&mut self.alpha);
        let quad: f64 = self.alpha.iter().map(|w| w * w).sum();
        self.chol.solve_upper(&mut self.alpha);
        self.lml = -0.5 * quad - self.chol.half_log_det() - 0.5 * n as f64 * LN_2PI;
    }
}

pub(crate) fn validate_period(p: Option<InputPeriod>, d: usize) -> Result<()> {
    if let Some(p) = p {
        if p.dim >= d {
            return Err(GpError::Invalid {
                field: "input_period.dim".into(),
                reason: format!(
                    "dimension {} out of range for {d}-dimensional inputs",
                    p.dim
                ),
            });
        }
        check_positive("input_period.period", p.period)?;
    }
    Ok(())
}

/// Result of conditioning: factor, mean, α and LML.
pub(crate) struct Conditioned {
    pub chol: Cholesky,
    pub llt: faer::linalg::solvers::Llt<f64>,
    pub jitter: f64,
    pub mean_value: f64,
    pub alpha: Vec<f64>,
    pub lml: f64,
}

impl Conditioned {
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        node: &Node,
        noise: f64,
        prior: PriorMean,
        inputs: &[f64],
        targets: &[f64],
        d: usize,
        jitter: &JitterSettings,
        capacity: usize,
    ) -> Result<Self> {
        let n = targets.len();
        let row = |i: usize| &inputs[i * d..(i + 1) * d];
        let mut k = Mat::<f64>::zeros(n, n);
        for j in 0..n {
            for i in j..n {
                let v = node.value(row(i), row(j));
                k[(i, j)] = v;
                k[(j, i)] = v;
            }
            k[(j, j)] += noise;
        }
        let (chol, llt, jit) = Cholesky::factor(&mut k, jitter, capacity.max(n))?;
        // Reuse the GaussianProcess helper for mean, α and LML.
        let mut alpha = Vec::with_capacity(capacity.max(n));
        let mut scratch = Vec::with_capacity(n);
        let mean_value = resolve_mean(prior, &chol, targets, &mut scratch, &mut alpha);
        alpha.clear();
        alpha.extend(targets.iter().map(|y| y - mean_value));
        chol.solve_lower(&mut alpha);
        let quad: f64 = alpha.iter().map(|w| w * w).sum();
        chol.solve_upper(&mut alpha);
        let lml = -0.5 * quad - chol.half_log_det() - 0.5 * n as f64 * LN_2PI;
        if !lml.is_finite() {
            return Err(GpError::NotPositiveDefinite { n, jitter: jit });
        }
        Ok(Self {
            chol,
            llt,
            jitter: jit,
            mean_value,
            alpha,
            lml,
        })
    }
}

fn resolve_mean(
    prior: PriorMean,
    chol: &Cholesky,
    targets: &[f64],
    u: &mut Vec<f64>,
    w: &mut Vec<f64>,
) -> f64 {
    let n = targets.len();
    match prior {
        PriorMean::Zero => 0.0,
        PriorMean::Constant { value } => value,
        PriorMean::DataMean => targets.iter().sum::<f64>() / n as f64,
        PriorMean::FittedConstant => {
            u.clear();
            u.resize(n, 1.0);
            chol.solve_lower(u);
            w.clear();
            w.extend_from_slice(targets);
            chol.solve_lower(w);
            let num: f64 = u.iter().zip(w.iter()).map(|(a, b)| a * b).sum();
            let den: f64 = u.iter().map(|a| a * a).sum();
            num / den
        }
    }
}

/// The log marginal likelihood of `data` under `kernel` with noise variance `noise`
/// and its gradient with respect to the log-hyperparameters
/// `θ = log [kernel hyperparameters..., σ_ω²]`:
///
/// `∂ log p / ∂θ_k = ½ tr((ααᵀ − K⁻¹) ∂K/∂θ_k)`, with `∂K/∂ log σ_ω² = σ_ω² I`.
///
/// For [`PriorMean::FittedConstant`] the mean is profiled out (`m = m̂(θ)`); since
/// `m̂` maximises the likelihood over `m`, the same formula is the total derivative.
///
/// # Errors
/// Kernel validation errors and [`GpError::NotPositiveDefinite`].
pub fn log_marginal_likelihood_at(
    kernel: &Kernel,
    noise_variance: f64,
    prior_mean: PriorMean,
    data: &Dataset,
    jitter: &JitterSettings,
) -> Result<(f64, Vec<f64>)> {
    let node = kernel.compile(data.input_dim)?;
    check_positive("noise_variance", noise_variance)?;
    let mut grad = vec![0.0; node.n_hyper() + 1];
    let lml = lml_grad_compiled(
        &node,
        noise_variance,
        prior_mean,
        data.inputs(),
        data.targets(),
        data.input_dim,
        jitter,
        &mut grad,
    )?;
    Ok((lml, grad))
}

/// [`log_marginal_likelihood_at`] on a compiled kernel, gradient written to `grad`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn lml_grad_compiled(
    node: &Node,
    noise: f64,
    prior: PriorMean,
    inputs: &[f64],
    targets: &[f64],
    d: usize,
    jitter: &JitterSettings,
    grad: &mut [f64],
) -> Result<f64> {
    let n = targets.len();
    let c = Conditioned::new(node, noise, prior, inputs, targets, d, jitter, n)?;
    // W = ααᵀ − K⁻¹ (full, symmetric).
    let mut w = c.llt.inverse();
    for j in 0..n {
        for i in 0..n {
            w[(i, j)] = c.alpha[i] * c.alpha[j] - w[(i, j)];
        }
    }
    let nh = node.n_hyper();
    grad.fill(0.0);
    let mut dk = vec![0.0; nh];
    let mut scratch = vec![0.0; node.hyper_scratch_len()];
    let row = |i: usize| &inputs[i * d..(i + 1) * d];
    let mut trace_w = 0.0;
    for j in 0..n {
        let xj = row(j);
        for i in j..n {
            node.value_hyper_grad(row(i), xj, &mut dk, &mut scratch);
            // Off-diagonal pairs count twice in the trace.
            let wij = if i == j { w[(i, i)] } else { 2.0 * w[(i, j)] };
            for (g, &dki) in grad[..nh].iter_mut().zip(&dk) {
                *g += wij * dki;
            }
        }
        trace_w += w[(j, j)];
    }
    for g in &mut grad[..nh] {
        *g *= 0.5;
    }
    grad[nh] = 0.5 * noise * trace_w;
    Ok(c.lml)
}
