//! Online mode: a sliding window over the newest `N_d` observations (MODEL.md §4), with
//! fixed hyperparameters, re-conditioned in O(N_d²) per observation.
//!
//! Dropping the oldest point is a rank-one *update* of the trailing block of the
//! Cholesky factor (`K₂₂ = L₂₂L₂₂ᵀ + l₁l₁ᵀ`, see the crate's `linalg`), appending the
//! newest is one forward solve (`l = L⁻¹ k(X, x)`, `l_nn = √(k(x,x) + σ_ω² − lᵀl)`);
//! then the prior mean, `α` and the likelihood are recomputed by triangular solves.
//! Nothing is refactored from scratch unless the appended pivot is not positive
//! (e.g. a repeated input with negligible noise), in which case the window is
//! refactored with jitter escalation.

use crate::error::{GpError, Result, check_finite};
use crate::gp::{Conditioned, GaussianProcess};

/// A GP over a sliding window of the newest `window` observations.
#[derive(Clone, Debug)]
pub struct OnlineGp {
    gp: GaussianProcess,
    window: usize,
    cross: Vec<f64>,
    scratch: Vec<f64>,
    refactorisations: usize,
}

impl OnlineGp {
    /// Starts a window of size `window` from a conditioned GP (its oldest points are
    /// dropped if it holds more than `window`). Storage is reserved here, so `push`
    /// does not allocate.
    ///
    /// ```
    /// # use dmpc_gp::{Dataset, GaussianProcess, Kernel, OnlineGp};
    /// let data = Dataset::new(&[vec![0.0], vec![0.1]], &[0.0, 0.1]).unwrap();
    /// let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[0.5]), data).build().unwrap();
    /// let mut online = OnlineGp::new(gp, 2).unwrap();
    /// online.push(&[0.2], 0.2).unwrap();
    /// assert_eq!(online.gp().len(), 2);
    /// ```
    ///
    /// # Errors
    /// [`GpError::Invalid`] if `window == 0`, [`GpError::TooManyPoints`] beyond
    /// [`MAX_EXACT_POINTS`](crate::MAX_EXACT_POINTS).
    pub fn new(mut gp: GaussianProcess, window: usize) -> Result<Self> {
        if window == 0 {
            return Err(GpError::Invalid {
                field: "window".into(),
                reason: "must be at least 1".into(),
            });
        }
        crate::error::check_exact_size("window", window)?;
        let d = gp.input_dim;
        while gp.len() > window {
            gp.chol.remove_first();
            gp.inputs.drain(..d);
            gp.targets.remove(0);
        }
        gp.chol.reserve(window);
        gp.inputs.reserve(window * d - gp.inputs.len());
        gp.targets.reserve(window - gp.targets.len());
        gp.alpha.reserve(window.saturating_sub(gp.alpha.len()));
        let mut scratch = Vec::with_capacity(window);
        gp.recondition_from_factor(&mut scratch);
        Ok(Self {
            gp,
            window,
            cross: vec![0.0; window],
            scratch,
            refactorisations: 0,
        })
    }

    /// Adds observation `(x, y)`, dropping the oldest if the window is full, and
    /// re-conditions.
    ///
    /// # Errors
    /// [`GpError::Dimension`] / [`GpError::NonFinite`] naming `x` or `y`;
    /// [`GpError::NotPositiveDefinite`] if even the fallback refactorisation fails (the
    /// GP then keeps the window without the new point).
    pub fn push(&mut self, x: &[f64], y: f64) -> Result<()> {
        let gp = &mut self.gp;
        let d = gp.input_dim;
        if x.len() != d {
            return Err(GpError::Dimension {
                field: "x".into(),
                expected: d,
                got: x.len(),
            });
        }
        check_finite("x", x)?;
        check_finite("y", &[y])?;
        if gp.len() == self.window {
            gp.chol.remove_first();
            gp.inputs.drain(..d);
            gp.targets.remove(0);
        }
        let n = gp.len();
        let start = gp.inputs.len();
        gp.inputs.extend_from_slice(x);
        if let Some(p) = gp.input_period {
            gp.inputs[start + p.dim] = gp.inputs[start + p.dim].rem_euclid(p.period);
        }
        let xn = &gp.inputs[start..start + d];
        for (i, c) in self.cross[..n].iter_mut().enumerate() {
            *c = gp.fast.value(xn, &gp.inputs[i * d..(i + 1) * d]);
        }
        let diag = gp.fast.value(xn, xn) + gp.noise_variance + gp.jitter;
        gp.targets.push(y);
        if gp.chol.append(&mut self.cross[..n], diag).is_err() {
            self.refactorisations += 1;
            match Conditioned::new(
                &gp.node,
                gp.noise_variance,
                gp.prior_mean,
                &gp.inputs,
                &gp.targets,
                d,
                &gp.jitter_settings,
                self.window,
            ) {
                Ok(c) => {
                    gp.chol = c.chol;
                    gp.jitter = c.jitter;
                }
                Err(e) => {
                    gp.inputs.truncate(start);
                    gp.targets.pop();
                    gp.recondition_from_factor(&mut self.scratch);
                    return Err(e);
                }
            }
        }
        gp.recondition_from_factor(&mut self.scratch);
        Ok(())
    }

    /// The GP conditioned on the current window (query it as usual).
    #[must_use]
    pub fn gp(&self) -> &GaussianProcess {
        &self.gp
    }

    /// The window size `N_d`.
    #[must_use]
    pub fn window(&self) -> usize {
        self.window
    }

    /// How often an append fell back to a full refactorisation.
    #[must_use]
    pub fn refactorisations(&self) -> usize {
        self.refactorisations
    }

    /// Gives the GP back.
    #[must_use]
    pub fn into_gp(self) -> GaussianProcess {
        self.gp
    }
}
