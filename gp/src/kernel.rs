//! Covariance kernels and their derivatives.
//!
//! A [`Kernel`] is a tree: leaves are a constant, the squared exponential (SE), the
//! Matérn 3/2 and 5/2 kernels (all with ARD length scales over a chosen set of input
//! dimensions) and a periodic kernel in one input dimension; inner nodes are sums and
//! products. With `d_j = a_j − b_j` and `r² = Σ_{j ∈ dims} d_j² / ℓ_j²`:
//!
//! | leaf | `k(a, b)` |
//! | --- | --- |
//! | `Constant` | `c` |
//! | `SquaredExponential` | `exp(−r²/2)` |
//! | `Matern32` | `(1 + √3 r) exp(−√3 r)` |
//! | `Matern52` | `(1 + √5 r + 5r²/3) exp(−√5 r)` |
//! | `Periodic` | `exp(−2 sin²(π d_p / P) / ℓ²)` (scikit-learn's `ExpSineSquared`) |
//!
//! The squared-exponential kernel of MODEL.md §4, `σ_η² exp(−½ (a−a')ᵀ M⁻² (a−a')) + δ σ_ω²`, is
//! [`Kernel::se_ard`] (the product of a `Constant` σ_η² and the SE leaf) plus the GP's
//! `noise_variance` σ_ω², which is not part of the kernel tree.
//!
//! Every kernel here is stationary (`k(a, b)` depends on `a − b` only), so `k(a, a)` is
//! a constant and its input derivatives vanish; the posterior variance derivatives use
//! this.
//!
//! **Hyperparameters** are the positive numbers of the leaves (`value`,
//! `length_scales`, `length_scale`, `period`), listed in tree order (depth first, left
//! to right) and handled by the optimiser as their natural logarithms.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::error::{GpError, Result, check_positive};

/// The most nodes (leaves, sums and products) a kernel tree may have. The tilt map's
/// kernel has 3 (`Constant × SquaredExponential`), the only kernel the workspace builds;
/// the cost of a kernel evaluation grows with its node count (a
/// 1000-term sum made one trial take about a minute), so 32 leaves room for hand-built
/// kernels and refuses a file that would stall a fit or a trial.
pub const MAX_KERNEL_NODES: usize = 32;

/// A covariance kernel (see the module documentation for the formulas).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Kernel {
    /// `k = value`.
    Constant {
        /// The constant (a variance when it multiplies another kernel).
        value: f64,
    },
    /// `k = exp(−r²/2)`, with one length scale per dimension in `dims`.
    SquaredExponential {
        /// ARD length scales ℓ_j, one per entry of `dims`.
        length_scales: Vec<f64>,
        /// The input dimensions this leaf acts on; `None` means all, in order.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        dims: Option<Vec<usize>>,
    },
    /// Matérn ν = 3/2: `k = (1 + √3 r) exp(−√3 r)`.
    Matern32 {
        /// ARD length scales ℓ_j, one per entry of `dims`.
        length_scales: Vec<f64>,
        /// The input dimensions this leaf acts on; `None` means all, in order.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        dims: Option<Vec<usize>>,
    },
    /// Matérn ν = 5/2: `k = (1 + √5 r + 5r²/3) exp(−√5 r)`.
    Matern52 {
        /// ARD length scales ℓ_j, one per entry of `dims`.
        length_scales: Vec<f64>,
        /// The input dimensions this leaf acts on; `None` means all, in order.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        dims: Option<Vec<usize>>,
    },
    /// `k = exp(−2 sin²(π (a_p − b_p) / P) / ℓ²)` in the single input dimension `dim`.
    Periodic {
        /// The length scale ℓ (relative to the period's sine, as in scikit-learn).
        length_scale: f64,
        /// The period P, in the unit of input `dim`.
        period: f64,
        /// The input dimension (e.g. 2 for the wave time `t_w` of `a = [qx, qy, t_w]`).
        dim: usize,
    },
    /// `k = Σ_i k_i`.
    Sum {
        /// The summands.
        terms: Vec<Kernel>,
    },
    /// `k = Π_i k_i`.
    Product {
        /// The factors.
        factors: Vec<Kernel>,
    },
}

impl std::ops::Add for Kernel {
    type Output = Kernel;
    /// The sum kernel; nested sums are flattened.
    fn add(self, rhs: Kernel) -> Kernel {
        let mut terms = Vec::new();
        for k in [self, rhs] {
            match k {
                Kernel::Sum { terms: t } => terms.extend(t),
                other => terms.push(other),
            }
        }
        Kernel::Sum { terms }
    }
}

impl std::ops::Mul for Kernel {
    type Output = Kernel;
    /// The product kernel; nested products are flattened.
    fn mul(self, rhs: Kernel) -> Kernel {
        let mut factors = Vec::new();
        for k in [self, rhs] {
            match k {
                Kernel::Product { factors: f } => factors.extend(f),
                other => factors.push(other),
            }
        }
        Kernel::Product { factors }
    }
}

impl Kernel {
    /// `σ² exp(−½ Σ_j d_j²/ℓ_j²)` over all input dimensions (MODEL.md §4's squared-exponential kernel without noise).
    ///
    /// ```
    /// let k = dmpc_gp::Kernel::se_ard(0.5, &[0.3, 0.3, 0.4]);
    /// assert_eq!(k.n_hyperparameters(), 4);
    /// ```
    #[must_use]
    pub fn se_ard(variance: f64, length_scales: &[f64]) -> Kernel {
        Kernel::Constant { value: variance }
            * Kernel::SquaredExponential {
                length_scales: length_scales.to_vec(),
                dims: None,
            }
    }

    /// `σ²` times the Matérn 3/2 kernel with ARD length scales over all dimensions.
    ///
    /// ```
    /// let k = dmpc_gp::Kernel::matern32_ard(1.0, &[1.0, 2.0]);
    /// assert_eq!(k.n_hyperparameters(), 3);
    /// ```
    #[must_use]
    pub fn matern32_ard(variance: f64, length_scales: &[f64]) -> Kernel {
        Kernel::Constant { value: variance }
            * Kernel::Matern32 {
                length_scales: length_scales.to_vec(),
                dims: None,
            }
    }

    /// `σ²` times the Matérn 5/2 kernel with ARD length scales over all dimensions.
    ///
    /// ```
    /// let k = dmpc_gp::Kernel::matern52_ard(1.0, &[1.0, 2.0]);
    /// assert_eq!(k.n_hyperparameters(), 3);
    /// ```
    #[must_use]
    pub fn matern52_ard(variance: f64, length_scales: &[f64]) -> Kernel {
        Kernel::Constant { value: variance }
            * Kernel::Matern52 {
                length_scales: length_scales.to_vec(),
                dims: None,
            }
    }

    /// `σ² · periodic(t) · SE(q)`: a periodic kernel in input `time_dim` times an SE
    /// kernel with ARD length scales over `space_dims` (MODEL.md §4).
    ///
    /// ```
    /// // a = [qx, qy, t_w]: period 2 s in dimension 2, SE in dimensions 0 and 1.
    /// let k = dmpc_gp::Kernel::periodic_se(0.1, 1.0, 2.0, 2, &[0.5, 0.5], &[0, 1]);
    /// assert_eq!(k.n_hyperparameters(), 5);
    /// ```
    #[must_use]
    pub fn periodic_se(
        variance: f64,
        periodic_length_scale: f64,
        period: f64,
        time_dim: usize,
        space_length_scales: &[f64],
        space_dims: &[usize],
    ) -> Kernel {
        Kernel::Constant { value: variance }
            * Kernel::Periodic {
                length_scale: periodic_length_scale,
                period,
                dim: time_dim,
            }
            * Kernel::SquaredExponential {
                length_scales: space_length_scales.to_vec(),
                dims: Some(space_dims.to_vec()),
            }
    }

    /// Number of hyperparameters in the tree.
    #[must_use]
    pub fn n_hyperparameters(&self) -> usize {
        match self {
            Kernel::Constant { .. } => 1,
            Kernel::SquaredExponential { length_scales, .. }
            | Kernel::Matern32 { length_scales, .. }
            | Kernel::Matern52 { length_scales, .. } => length_scales.len(),
            Kernel::Periodic { .. } => 2,
            Kernel::Sum { terms: ks } | Kernel::Product { factors: ks } => {
                ks.iter().map(Kernel::n_hyperparameters).sum()
            }
        }
    }

    /// Field paths of the hyperparameters in tree order, e.g.
    /// `kernel.factors[1].length_scales[0]`.
    #[must_use]
    pub fn hyperparameter_names(&self) -> Vec<String> {
        let mut out = Vec::new();
        self.names_into("kernel", &mut out);
        out
    }

    fn names_into(&self, path: &str, out: &mut Vec<String>) {
        match self {
            Kernel::Constant { .. } => out.push(format!("{path}.value")),
            Kernel::SquaredExponential { length_scales, .. }
            | Kernel::Matern32 { length_scales, .. }
            | Kernel::Matern52 { length_scales, .. } => {
                for i in 0..length_scales.len() {
                    out.push(format!("{path}.length_scales[{i}]"));
                }
            }
            Kernel::Periodic { .. } => {
                out.push(format!("{path}.length_scale"));
                out.push(format!("{path}.period"));
            }
            Kernel::Sum { terms } => {
                for (i, k) in terms.iter().enumerate() {
                    k.names_into(&format!("{path}.terms[{i}]"), out);
                }
            }
            Kernel::Product { factors } => {
                for (i, k) in factors.iter().enumerate() {
                    k.names_into(&format!("{path}.factors[{i}]"), out);
                }
            }
        }
    }

    /// The hyperparameters (natural values) in tree order.
    #[must_use]
    pub fn hyperparameters(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.n_hyperparameters());
        self.values_into(&mut out);
        out
    }

    fn values_into(&self, out: &mut Vec<f64>) {
        match self {
            Kernel::Constant { value } => out.push(*value),
            Kernel::SquaredExponential { length_scales, .. }
            | Kernel::Matern32 { length_scales, .. }
            | Kernel::Matern52 { length_scales, .. } => out.extend_from_slice(length_scales),
            Kernel::Periodic {
                length_scale,
                period,
                ..
            } => {
                out.push(*length_scale);
                out.push(*period);
            }
            Kernel::Sum { terms: ks } | Kernel::Product { factors: ks } => {
                for k in ks {
                    k.values_into(out);
                }
            }
        }
    }

    /// Replaces the hyperparameters by `values` (natural values, tree order).
    ///
    /// # Errors
    /// [`GpError::Dimension`] if `values` has the wrong length; [`GpError::NonPositive`]
    /// or [`GpError::NonFinite`] naming the hyperparameter if a value is not a positive
    /// finite number.
    pub fn set_hyperparameters(&mut self, values: &[f64]) -> Result<()> {
        if values.len() != self.n_hyperparameters() {
            return Err(GpError::Dimension {
                field: "hyperparameters".into(),
                expected: self.n_hyperparameters(),
                got: values.len(),
            });
        }
        let names = self.hyperparameter_names();
        for (name, &v) in names.iter().zip(values) {
            check_positive(name, v)?;
        }
        let mut it = values.iter().copied();
        self.set_from(&mut it);
        Ok(())
    }

    fn set_from(&mut self, it: &mut impl Iterator<Item = f64>) {
        match self {
            Kernel::Constant { value } => *value = it.next().unwrap_or(*value),
            Kernel::SquaredExponential { length_scales, .. }
            | Kernel::Matern32 { length_scales, .. }
            | Kernel::Matern52 { length_scales, .. } => {
                for l in length_scales.iter_mut() {
                    *l = it.next().unwrap_or(*l);
                }
            }
            Kernel::Periodic {
                length_scale,
                period,
                ..
            } => {
                *length_scale = it.next().unwrap_or(*length_scale);
                *period = it.next().unwrap_or(*period);
            }
            Kernel::Sum { terms: ks } | Kernel::Product { factors: ks } => {
                for k in ks {
                    k.set_from(it);
                }
            }
        }
    }

    /// Nodes of the tree: leaves, sums and products, each counted once.
    ///
    /// ```
    /// # use dmpc_gp::Kernel;
    /// assert_eq!(Kernel::se_ard(1.0, &[1.0, 2.0]).node_count(), 3);
    /// ```
    #[must_use]
    pub fn node_count(&self) -> usize {
        match self {
            Kernel::Sum { terms: ks } | Kernel::Product { factors: ks } => {
                1 + ks.iter().map(Kernel::node_count).sum::<usize>()
            }
            _ => 1,
        }
    }

    /// Checks the tree against an input dimension `input_dim`: at most
    /// [`MAX_KERNEL_NODES`] nodes, dimension indices in range and not repeated, one length
    /// scale per dimension, positive finite hyperparameters, non-empty sums and products.
    /// Errors name the field under `path` (e.g. `kernel.factors[1].length_scales[2]`).
    /// The tree's depth is at most its node count; a model file's is bounded before that
    /// by the JSON parser's recursion limit (128).
    ///
    /// # Errors
    /// [`GpError::Dimension`], [`GpError::Invalid`], [`GpError::NonPositive`] or
    /// [`GpError::NonFinite`].
    pub fn validate(&self, input_dim: usize, path: &str) -> Result<()> {
        let nodes = self.node_count();
        if nodes > MAX_KERNEL_NODES {
            return Err(GpError::Invalid {
                field: path.to_owned(),
                reason: format!(
                    "{nodes} nodes (leaves, sums and products) exceed the limit of {MAX_KERNEL_NODES}: every node is evaluated for each of the n² pairs of points at every likelihood evaluation and prediction"
                ),
            });
        }
        self.validate_tree(input_dim, path)
    }

    fn validate_tree(&self, input_dim: usize, path: &str) -> Result<()> {
        match self {
            Kernel::Constant { value } => check_positive(&format!("{path}.value"), *value),
            Kernel::SquaredExponential {
                length_scales,
                dims,
            }
            | Kernel::Matern32 {
                length_scales,
                dims,
            }
            | Kernel::Matern52 {
                length_scales,
                dims,
            } => {
                let expected = match dims {
                    None => input_dim,
                    Some(ds) => {
                        if ds.is_empty() {
                            return Err(GpError::Invalid {
                                field: format!("{path}.dims"),
                                reason: "must not be empty".into(),
                            });
                        }
                        for (i, &d) in ds.iter().enumerate() {
                            if d >= input_dim {
                                return Err(GpError::Invalid {
                                    field: format!("{path}.dims[{i}]"),
                                    reason: format!(
                                        "dimension {d} out of range for {input_dim}-dimensional inputs"
                                    ),
                                });
                            }
                            if ds[..i].contains(&d) {
                                return Err(GpError::Invalid {
                                    field: format!("{path}.dims[{i}]"),
                                    reason: format!("dimension {d} repeated"),
                                });
                            }
                        }
                        ds.len()
                    }
                };
                if length_scales.len() != expected {
                    return Err(GpError::Dimension {
                        field: format!("{path}.length_scales"),
                        expected,
                        got: length_scales.len(),
                    });
                }
                for (i, &l) in length_scales.iter().enumerate() {
                    check_positive(&format!("{path}.length_scales[{i}]"), l)?;
                }
                Ok(())
            }
            Kernel::Periodic {
                length_scale,
                period,
                dim,
            } => {
                if *dim >= input_dim {
                    return Err(GpError::Invalid {
                        field: format!("{path}.dim"),
                        reason: format!(
                            "dimension {dim} out of range for {input_dim}-dimensional inputs"
                        ),
                    });
                }
                check_positive(&format!("{path}.length_scale"), *length_scale)?;
                check_positive(&format!("{path}.period"), *period)
            }
            Kernel::Sum { terms: ks } | Kernel::Product { factors: ks } => {
                let name = if matches!(self, Kernel::Sum { .. }) {
                    "terms"
                } else {
                    "factors"
                };
                if ks.is_empty() {
                    return Err(GpError::Invalid {
                        field: format!("{path}.{name}"),
                        reason: "must not be empty".into(),
                    });
                }
                for (i, k) in ks.iter().enumerate() {
                    k.validate_tree(input_dim, &format!("{path}.{name}[{i}]"))?;
                }
                Ok(())
            }
        }
    }

    /// Validates and compiles the tree for `input_dim`-dimensional inputs.
    pub(crate) fn compile(&self, input_dim: usize) -> Result<Node> {
        self.validate(input_dim, "kernel")?;
        Ok(self.compile_unchecked(input_dim))
    }

    fn compile_unchecked(&self, input_dim: usize) -> Node {
        let radial = |kind: Radial, length_scales: &[f64], dims: &Option<Vec<usize>>| {
            let active: Vec<usize> = match dims {
                Some(ds) => ds.clone(),
                None => (0..input_dim).collect(),
            };
            let mut inv_ls2 = vec![0.0; input_dim];
            for (&d, &l) in active.iter().zip(length_scales) {
                inv_ls2[d] = 1.0 / (l * l);
            }
            Node::Radial {
                kind,
                inv_ls2,
                active,
            }
        };
        match self {
            Kernel::Constant { value } => Node::Constant(*value),
            Kernel::SquaredExponential {
                length_scales,
                dims,
            } => radial(Radial::Se, length_scales, dims),
            Kernel::Matern32 {
                length_scales,
                dims,
            } => radial(Radial::Matern32, length_scales, dims),
            Kernel::Matern52 {
                length_scales,
                dims,
            } => radial(Radial::Matern52, length_scales, dims),
            Kernel::Periodic {
                length_scale,
                period,
                dim,
            } => Node::Periodic {
                dim: *dim,
                inv_ls2: 1.0 / (length_scale * length_scale),
                period: *period,
            },
            Kernel::Sum { terms } => Node::Sum(
                terms
                    .iter()
                    .map(|k| k.compile_unchecked(input_dim))
                    .collect(),
            ),
            Kernel::Product { factors } => Node::Product(
                factors
                    .iter()
                    .map(|k| k.compile_unchecked(input_dim))
                    .collect(),
            ),
        }
    }
}

/// The radial leaf kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Radial {
    Se,
    Matern32,
    Matern52,
}

/// A kernel compiled for a fixed input dimension: inverse squared length scales are
/// stored over all input dimensions (zero where a leaf is inactive), so derivatives
/// with respect to any input need no index lookup.
#[derive(Clone, Debug)]
pub(crate) enum Node {
    Constant(f64),
    Radial {
        kind: Radial,
        /// `1/ℓ_j²` for every input dimension (0 outside `active`).
        inv_ls2: Vec<f64>,
        /// The active dimensions, in the order of the length scales.
        active: Vec<usize>,
    },
    Periodic {
        dim: usize,
        inv_ls2: f64,
        period: f64,
    },
    Sum(Vec<Node>),
    Product(Vec<Node>),
    /// `scale · k` (only in [`Node::simplified`] trees, used for prediction).
    Scaled(f64, Box<Node>),
}

const SQRT3: f64 = 1.732_050_807_568_877_2;
const SQRT5: f64 = 2.236_067_977_499_79;

impl Node {
    /// The same kernel with the constants of every product folded into one scale,
    /// for fast prediction (`c · SE` becomes one leaf evaluation and a multiply).
    /// The hyperparameter gradient must use the original tree.
    pub(crate) fn simplified(&self) -> Node {
        match self {
            Node::Sum(ks) => Node::Sum(ks.iter().map(Node::simplified).collect()),
            Node::Product(ks) => {
                let mut scale = 1.0;
                let mut rest = Vec::new();
                for k in ks {
                    match k.simplified() {
                        Node::Constant(c) => scale *= c,
                        Node::Scaled(c, inner) => {
                            scale *= c;
                            rest.push(*inner);
                        }
                        other => rest.push(other),
                    }
                }
                let inner = match rest.len() {
                    0 => return Node::Constant(scale),
                    1 => rest.pop().unwrap_or(Node::Constant(1.0)),
                    _ => Node::Product(rest),
                };
                // Exactly one: no constant factor was folded (or they multiply to 1).
                #[allow(clippy::float_cmp)]
                let unit = scale == 1.0;
                if unit {
                    inner
                } else {
                    Node::Scaled(scale, Box::new(inner))
                }
            }
            Node::Scaled(c, inner) => Node::Scaled(*c, Box::new(inner.simplified())),
            other => other.clone(),
        }
    }

    /// `(c, k)` with `self = c · k`: the top-level scale and the rest.
    #[inline]
    pub(crate) fn split_scale(&self) -> (f64, &Node) {
        match self {
            Node::Scaled(c, k) => (*c, k),
            other => (1.0, other),
        }
    }

    /// Number of hyperparameters of this subtree.
    pub(crate) fn n_hyper(&self) -> usize {
        match self {
            Node::Constant(_) => 1,
            Node::Radial { active, .. } => active.len(),
            Node::Periodic { .. } => 2,
            Node::Sum(ks) | Node::Product(ks) => ks.iter().map(Node::n_hyper).sum(),
            Node::Scaled(_, k) => k.n_hyper(),
        }
    }

    /// `k(a, b)`.
    #[inline]
    pub(crate) fn value(&self, a: &[f64], b: &[f64]) -> f64 {
        match self {
            Node::Constant(c) => *c,
            Node::Radial {
                kind,
                inv_ls2,
                active,
            } => {
                let mut r2 = 0.0;
                for &j in active {
                    let d = a[j] - b[j];
                    r2 += d * d * inv_ls2[j];
                }
                radial_value(*kind, r2)
            }
            Node::Periodic {
                dim,
                inv_ls2,
                period,
            } => {
                let s = (PI * (a[*dim] - b[*dim]) / period).sin();
                (-2.0 * s * s * inv_ls2).exp()
            }
            Node::Sum(ks) => ks.iter().map(|k| k.value(a, b)).sum(),
            Node::Product(ks) => ks.iter().map(|k| k.value(a, b)).product(),
            Node::Scaled(c, k) => c * k.value(a, b),
        }
    }

    /// Scratch length needed by [`Node::value_hyper_grad`].
    pub(crate) fn hyper_scratch_len(&self) -> usize {
        match self {
            Node::Sum(ks) => ks.iter().map(Node::hyper_scratch_len).max().unwrap_or(0),
            Node::Product(ks) => {
                ks.len() + ks.iter().map(Node::hyper_scratch_len).max().unwrap_or(0)
            }
            Node::Scaled(_, k) => k.hyper_scratch_len(),
            _ => 0,
        }
    }

    /// Returns `k(a, b)` and writes `∂k/∂ log θ_i` for this subtree's hyperparameters
    /// (tree order) into `grad` (length [`Node::n_hyper`]).
    pub(crate) fn value_hyper_grad(
        &self,
        a: &[f64],
        b: &[f64],
        grad: &mut [f64],
        scratch: &mut [f64],
    ) -> f64 {
        match self {
            Node::Constant(c) => {
                grad[0] = *c;
                *c
            }
            Node::Radial {
                kind,
                inv_ls2,
                active,
            } => {
                // q_j = d_j²/ℓ_j² and ∂r/∂log ℓ_j = −q_j / r.
                let mut r2 = 0.0;
                for (g, &j) in grad.iter_mut().zip(active) {
                    let d = a[j] - b[j];
                    let q = d * d * inv_ls2[j];
                    *g = q;
                    r2 += q;
                }
                // ∂k/∂log ℓ_j = factor · q_j with factor = −(dk/dr)/r.
                let (k, factor) = match kind {
                    Radial::Se => {
                        let k = (-0.5 * r2).exp();
                        (k, k)
                    }
                    Radial::Matern32 => {
                        let r = r2.sqrt();
                        let e = (-SQRT3 * r).exp();
                        ((1.0 + SQRT3 * r) * e, 3.0 * e)
                    }
                    Radial::Matern52 => {
                        let r = r2.sqrt();
                        let e = (-SQRT5 * r).exp();
                        (
                            (1.0 + SQRT5 * r + 5.0 / 3.0 * r2) * e,
                            5.0 / 3.0 * (1.0 + SQRT5 * r) * e,
                        )
                    }
                };
                for g in grad.iter_mut() {
                    *g *= factor;
                }
                k
            }
            Node::Periodic {
                dim,
                inv_ls2,
                period,
            } => {
                let d = a[*dim] - b[*dim];
                let arg = PI * d / period;
                let s = arg.sin();
                let k = (-2.0 * s * s * inv_ls2).exp();
                grad[0] = k * 4.0 * s * s * inv_ls2;
                grad[1] = k * 2.0 * arg * inv_ls2 * (2.0 * arg).sin();
                k
            }
            Node::Sum(ks) => {
                let mut total = 0.0;
                let mut off = 0;
                for k in ks {
                    let m = k.n_hyper();
                    total += k.value_hyper_grad(a, b, &mut grad[off..off + m], scratch);
                    off += m;
                }
                total
            }
            Node::Product(ks) => {
                let (vals, rest) = scratch.split_at_mut(ks.len());
                let mut off = 0;
                for (k, v) in ks.iter().zip(vals.iter_mut()) {
                    let m = k.n_hyper();
                    *v = k.value_hyper_grad(a, b, &mut grad[off..off + m], rest);
                    off += m;
                }
                // Each child's block is scaled by the product of the other children.
                let mut off = 0;
                for (i, k) in ks.iter().enumerate() {
                    let m = k.n_hyper();
                    let others: f64 = vals
                        .iter()
                        .enumerate()
                        .filter(|&(j, _)| j != i)
                        .map(|(_, v)| *v)
                        .product();
                    for g in &mut grad[off..off + m] {
                        *g *= others;
                    }
                    off += m;
                }
                vals.iter().product()
            }
            // Not reached from the likelihood (it uses unsimplified trees): the
            // gradient of the inner hyperparameters only.
            Node::Scaled(c, k) => {
                let v = k.value_hyper_grad(a, b, grad, scratch);
                for g in grad.iter_mut() {
                    *g *= c;
                }
                c * v
            }
        }
    }

    /// Scratch length needed by [`Node::input_derivatives`] for `m` derivative dims.
    pub(crate) fn deriv_scratch_len(&self, m: usize) -> usize {
        let s = 1 + m + m * m;
        match self {
            Node::Sum(ks) | Node::Product(ks) => {
                s + ks.iter().map(|k| k.deriv_scratch_len(m)).max().unwrap_or(0)
            }
            Node::Scaled(_, k) => k.deriv_scratch_len(m),
            _ => 0,
        }
    }

    /// Writes `[k, ∇k, ∇²k]` with respect to the first argument `a`, restricted to the
    /// input dimensions `dims` (`m = dims.len()`), into `out` (length `1 + m + m²`,
    /// Hessian row-major).
    pub(crate) fn input_derivatives(
        &self,
        a: &[f64],
        b: &[f64],
        dims: &[usize],
        out: &mut [f64],
        scratch: &mut [f64],
    ) {
        let m = dims.len();
        match self {
            Node::Constant(c) => {
                out.fill(0.0);
                out[0] = *c;
            }
            Node::Radial {
                kind,
                inv_ls2,
                active,
            } => {
                let mut r2 = 0.0;
                for &j in active {
                    let d = a[j] - b[j];
                    r2 += d * d * inv_ls2[j];
                }
                // With u_j = d_j/ℓ_j²: ∇k = −φ u and ∇²k = ψ u uᵀ − φ diag(1/ℓ²), where
                // SE: φ = k, ψ = k; M32: φ = 3e, ψ = 3√3 e / r;
                // M52: φ = 5/3 (1 + √5 r) e, ψ = 25/3 e.
                let (k, phi, psi) = radial_coefficients(*kind, r2);
                out[0] = k;
                let (g, h) = out[1..].split_at_mut(m);
                // g ← u first, then H from u, then g ← −φ u.
                for (gp, &j) in g.iter_mut().zip(dims) {
                    *gp = (a[j] - b[j]) * inv_ls2[j];
                }
                // (`chunks_exact_mut` needs a nonzero length: no dimensions, no Hessian.)
                for (p, (hrow, &jp)) in h.chunks_exact_mut(m.max(1)).zip(dims).enumerate() {
                    let up = psi * g[p];
                    for (hv, &uq) in hrow.iter_mut().zip(g.iter()) {
                        *hv = up * uq;
                    }
                    hrow[p] -= phi * inv_ls2[jp];
                }
                for gp in g.iter_mut() {
                    *gp *= -phi;
                }
            }
            Node::Periodic {
                dim,
                inv_ls2,
                period,
            } => {
                let d = a[*dim] - b[*dim];
                let w = 2.0 * PI / period;
                let s = (0.5 * w * d).sin();
                let k = (-2.0 * s * s * inv_ls2).exp();
                // ∂k/∂a_p = k g, g = −(w/ℓ²) sin(w d); ∂²k/∂a_p² = k (g² + g'),
                // g' = −(w²/ℓ²) cos(w d).
                let g = -w * inv_ls2 * (w * d).sin();
                let gp = -w * w * inv_ls2 * (w * d).cos();
                out.fill(0.0);
                out[0] = k;
                if let Some(p) = dims.iter().position(|&j| j == *dim) {
                    out[1 + p] = k * g;
                    out[1 + m + p * m + p] = k * (g * g + gp);
                }
            }
            Node::Sum(ks) => {
                let s = 1 + m + m * m;
                let (child, rest) = scratch.split_at_mut(s);
                out.fill(0.0);
                for k in ks {
                    k.input_derivatives(a, b, dims, child, rest);
                    for (o, c) in out.iter_mut().zip(child.iter()) {
                        *o += c;
                    }
                }
            }
            Node::Product(ks) => {
                let s = 1 + m + m * m;
                let (child, rest) = scratch.split_at_mut(s);
                let Some((first, others)) = ks.split_first() else {
                    out.fill(0.0);
                    out[0] = 1.0;
                    return;
                };
                first.input_derivatives(a, b, dims, out, rest);
                for k in others {
                    k.input_derivatives(a, b, dims, child, rest);
                    combine_product(out, child, m);
                }
            }
            Node::Scaled(c, k) => {
                k.input_derivatives(a, b, dims, out, scratch);
                for o in out.iter_mut() {
                    *o *= c;
                }
            }
        }
    }
}

/// `out ← out · child` for `[value, gradient, Hessian]` triples:
/// `∇(fg) = f∇g + g∇f`, `∇²(fg) = f∇²g + g∇²f + ∇f∇gᵀ + ∇g∇fᵀ`.
#[inline]
fn combine_product(out: &mut [f64], child: &[f64], m: usize) {
    let f = out[0];
    let g = child[0];
    for p in 0..m {
        let fp = out[1 + p];
        let gp = child[1 + p];
        for q in 0..m {
            let idx = 1 + m + p * m + q;
            out[idx] = f * child[idx] + g * out[idx] + fp * child[1 + q] + gp * out[1 + q];
        }
    }
    for p in 0..m {
        out[1 + p] = f * child[1 + p] + g * out[1 + p];
    }
    out[0] = f * g;
}

/// `(k, φ, ψ)` of a radial leaf at `r²`, such that with `u_j = d_j/ℓ_j²`
/// `∇k = −φ u` and `∇²k = ψ u uᵀ − φ diag(1/ℓ²)`:
/// SE: `φ = ψ = k`; Matérn 3/2: `φ = 3e`, `ψ = 3√3 e / r` (`e = exp(−√3 r)`; ψ u uᵀ → 0
/// as r → 0); Matérn 5/2: `φ = 5/3 (1 + √5 r) e`, `ψ = 25/3 e` (`e = exp(−√5 r)`).
#[inline]
pub(crate) fn radial_coefficients(kind: Radial, r2: f64) -> (f64, f64, f64) {
    match kind {
        Radial::Se => {
            let k = (-0.5 * r2).exp();
            (k, k, k)
        }
        Radial::Matern32 => {
            let r = r2.sqrt();
            let e = (-SQRT3 * r).exp();
            let psi = if r > 0.0 { 3.0 * SQRT3 * e / r } else { 0.0 };
            ((1.0 + SQRT3 * r) * e, 3.0 * e, psi)
        }
        Radial::Matern52 => {
            let r = r2.sqrt();
            let e = (-SQRT5 * r).exp();
            (
                (1.0 + SQRT5 * r + 5.0 / 3.0 * r2) * e,
                5.0 / 3.0 * (1.0 + SQRT5 * r) * e,
                25.0 / 3.0 * e,
            )
        }
    }
}

/// `k` of a radial leaf at `r²`.
#[inline]
pub(crate) fn radial_value(kind: Radial, r2: f64) -> f64 {
    match kind {
        Radial::Se => (-0.5 * r2).exp(),
        Radial::Matern32 => {
            let r = r2.sqrt();
            (1.0 + SQRT3 * r) * (-SQRT3 * r).exp()
        }
        Radial::Matern52 => {
            let r = r2.sqrt();
            (1.0 + SQRT5 * r + 5.0 / 3.0 * r2) * (-SQRT5 * r).exp()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tree_of_more_than_the_node_limit_is_refused_naming_the_count() {
        let leaf = Kernel::Constant { value: 1.0 };
        let at_limit = Kernel::Sum {
            terms: vec![leaf.clone(); MAX_KERNEL_NODES - 1],
        };
        assert_eq!(at_limit.node_count(), MAX_KERNEL_NODES);
        at_limit.validate(1, "kernel").unwrap();
        let nested = Kernel::Product {
            factors: vec![at_limit, leaf],
        };
        let e = nested.validate(1, "kernel").unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid `kernel`: 34 nodes (leaves, sums and products) exceed the limit of 32: every node is evaluated for each of the n² pairs of points at every likelihood evaluation and prediction"
        );
    }

    /// Every kernel shape, for 3-dimensional inputs.
    pub(crate) fn all_kernels() -> Vec<(&'static str, Kernel)> {
        vec![
            ("se", Kernel::se_ard(0.7, &[0.4, 0.9, 0.6])),
            ("matern32", Kernel::matern32_ard(1.3, &[0.5, 0.8, 1.1])),
            ("matern52", Kernel::matern52_ard(0.9, &[0.6, 0.7, 0.5])),
            (
                "periodic_se",
                Kernel::periodic_se(0.5, 0.8, 2.0, 2, &[0.5, 0.7], &[0, 1]),
            ),
            (
                "sum",
                Kernel::se_ard(0.5, &[0.4, 0.9, 0.6])
                    + Kernel::Constant { value: 0.2 }
                        * Kernel::Matern32 {
                            length_scales: vec![0.7, 0.3],
                            dims: Some(vec![2, 0]),
                        },
            ),
            (
                "product_of_sums",
                (Kernel::Constant { value: 0.3 }
                    + Kernel::Periodic {
                        length_scale: 1.1,
                        period: 1.3,
                        dim: 1,
                    })
                    * Kernel::Matern52 {
                        length_scales: vec![0.9, 0.4],
                        dims: Some(vec![0, 2]),
                    },
            ),
        ]
    }

    const A: [f64; 3] = [0.31, -0.22, 0.73];
    const B: [f64; 3] = [-0.12, 0.41, 1.35];

    #[test]
    fn input_derivatives_match_finite_differences() {
        let h = 1e-5;
        for (name, k) in all_kernels() {
            let node = k.compile(3).unwrap();
            for dims in [vec![0, 1, 2], vec![0, 1], vec![2]] {
                let m = dims.len();
                let mut out = vec![0.0; 1 + m + m * m];
                let mut scratch = vec![0.0; node.deriv_scratch_len(m)];
                node.input_derivatives(&A, &B, &dims, &mut out, &mut scratch);
                assert!((out[0] - node.value(&A, &B)).abs() < 1e-14, "{name}");
                for (p, &jp) in dims.iter().enumerate() {
                    let mut ap = A;
                    let mut am = A;
                    ap[jp] += h;
                    am[jp] -= h;
                    let fd = (node.value(&ap, &B) - node.value(&am, &B)) / (2.0 * h);
                    assert!(
                        (out[1 + p] - fd).abs() < 1e-8,
                        "{name} grad {p}: {} vs {fd}",
                        out[1 + p]
                    );
                    // Hessian row p from central differences of the analytic gradient.
                    let mut op = vec![0.0; out.len()];
                    let mut om = vec![0.0; out.len()];
                    node.input_derivatives(&ap, &B, &dims, &mut op, &mut scratch);
                    node.input_derivatives(&am, &B, &dims, &mut om, &mut scratch);
                    for q in 0..m {
                        let fd = (op[1 + q] - om[1 + q]) / (2.0 * h);
                        let an = out[1 + m + p * m + q];
                        assert!((an - fd).abs() < 1e-7, "{name} hess {p},{q}: {an} vs {fd}");
                    }
                }
            }
        }
    }

    #[test]
    fn simplified_tree_gives_the_same_derivatives() {
        for (name, k) in all_kernels() {
            let node = k.compile(3).unwrap();
            let fast = node.simplified();
            let dims = [0, 2];
            let mut o1 = vec![0.0; 7];
            let mut o2 = vec![0.0; 7];
            let mut s1 = vec![0.0; node.deriv_scratch_len(2)];
            let mut s2 = vec![0.0; fast.deriv_scratch_len(2)];
            node.input_derivatives(&A, &B, &dims, &mut o1, &mut s1);
            fast.input_derivatives(&A, &B, &dims, &mut o2, &mut s2);
            for (x, y) in o1.iter().zip(&o2) {
                assert!((x - y).abs() < 1e-14, "{name}");
            }
            assert!(
                (node.value(&A, &B) - fast.value(&A, &B)).abs() < 1e-14,
                "{name}"
            );
        }
    }

    #[test]
    fn hyperparameter_gradient_matches_finite_differences() {
        let h = 1e-6;
        for (name, k) in all_kernels() {
            let node = k.compile(3).unwrap();
            let nh = node.n_hyper();
            assert_eq!(nh, k.n_hyperparameters(), "{name}");
            let mut grad = vec![0.0; nh];
            let mut scratch = vec![0.0; node.hyper_scratch_len()];
            let v = node.value_hyper_grad(&A, &B, &mut grad, &mut scratch);
            assert!((v - node.value(&A, &B)).abs() < 1e-14, "{name}");
            let theta = k.hyperparameters();
            for i in 0..nh {
                let eval = |dl: f64| {
                    let mut t = theta.clone();
                    t[i] *= dl.exp();
                    let mut kk = k.clone();
                    kk.set_hyperparameters(&t).unwrap();
                    kk.compile(3).unwrap().value(&A, &B)
                };
                let fd = (eval(h) - eval(-h)) / (2.0 * h);
                assert!(
                    (grad[i] - fd).abs() < 1e-8,
                    "{name} dk/dlog theta[{i}]: {} vs {fd}",
                    grad[i]
                );
            }
        }
    }

    #[test]
    fn validation_names_the_field() {
        let k = Kernel::se_ard(1.0, &[0.5, -1.0, 0.5]);
        let e = k.validate(3, "kernel").unwrap_err().to_string();
        assert!(e.contains("kernel.factors[1].length_scales[1]"), "{e}");
        let e = k.validate(2, "kernel").unwrap_err().to_string();
        assert!(e.contains("kernel.factors[1].length_scales"), "{e}");
        let k = Kernel::periodic_se(1.0, 1.0, 2.0, 3, &[1.0], &[0]);
        let e = k.validate(3, "kernel").unwrap_err().to_string();
        assert!(e.contains("kernel.factors[1].dim"), "{e}");
        let k = Kernel::SquaredExponential {
            length_scales: vec![1.0, 1.0],
            dims: Some(vec![0, 0]),
        };
        assert!(
            k.validate(3, "kernel")
                .unwrap_err()
                .to_string()
                .contains("dims[1]")
        );
        let k = Kernel::Constant { value: f64::NAN };
        assert!(matches!(
            k.validate(3, "kernel"),
            Err(GpError::NonFinite { .. })
        ));
    }

    #[test]
    fn names_and_values_round_trip() {
        let mut k = Kernel::periodic_se(0.5, 0.8, 2.0, 2, &[0.5, 0.7], &[0, 1]);
        assert_eq!(
            k.hyperparameter_names(),
            [
                "kernel.factors[0].value",
                "kernel.factors[1].length_scale",
                "kernel.factors[1].period",
                "kernel.factors[2].length_scales[0]",
                "kernel.factors[2].length_scales[1]"
            ]
        );
        k.set_hyperparameters(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!(k.hyperparameters(), [1.0, 2.0, 3.0, 4.0, 5.0]);
        assert!(k.set_hyperparameters(&[1.0; 4]).is_err());
        assert!(k.set_hyperparameters(&[1.0, 1.0, 0.0, 1.0, 1.0]).is_err());
    }
}
