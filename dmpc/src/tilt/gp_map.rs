//! The learned tilt map (MODEL.md §4): a GP over `a = [qx, qy, t_w]` whose posterior mean
//! `μ` stands for `f_w` and whose latent variance `σ²` is the map's uncertainty, with
//! their gradients and Hessians in `q` from the `gp` crate.
//!
//! In online mode the GP is an [`OnlineGp`] sliding window that the platform extends
//! with its own tilt measurements while it drives; every holder of the map (both MPCs,
//! in the simulator) sees the update, because the map is shared behind an `Rc` and
//! mutated through a `RefCell` only by [`GpMap::observe`] and [`GpMap::recondition`].

use std::cell::RefCell;

use gp::{GaussianProcess, GpError, OnlineGp, Workspace};

use super::{MapValue, TiltMap};

/// The wave period assumed when the GP does not wrap its time input, s (MODEL.md §3).
pub const DEFAULT_PERIOD_SECS: f64 = 2.0;

#[derive(Debug)]
enum Model {
    Fixed(GaussianProcess),
    Online(OnlineGp),
}

impl Model {
    fn gp(&self) -> &GaussianProcess {
        match self {
            Model::Fixed(gp) => gp,
            Model::Online(online) => online.gp(),
        }
    }
}

#[derive(Debug)]
struct Inner {
    model: Model,
    workspace: Workspace,
    /// Observations waiting for the next re-conditioning (online mode).
    pending: Vec<([f64; 3], f64)>,
}

/// A GP tilt map behind the [`TiltMap`] interface.
#[derive(Debug)]
pub struct GpMap {
    inner: RefCell<Inner>,
    period_secs: f64,
}

impl GpMap {
    /// Wraps a conditioned GP over `[qx, qy, t_w]`.
    ///
    /// # Errors
    /// [`GpError::Dimension`] if the GP's inputs are not 3-dimensional.
    pub fn new(gp: GaussianProcess) -> Result<Self, GpError> {
        Self::from_model(Model::Fixed(gp))
    }

    /// Wraps a GP in online mode: a sliding window of the newest `window` observations.
    ///
    /// # Errors
    /// As [`GpMap::new`]; [`GpError::Invalid`] for `window == 0`.
    pub fn online(gp: GaussianProcess, window: usize) -> Result<Self, GpError> {
        Self::from_model(Model::Online(OnlineGp::new(gp, window)?))
    }

    /// Loads a model file (MODEL.md §4) and re-factorises it.
    ///
    /// # Errors
    /// Any error of reading, parsing or validating the file, naming the field.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, GpError> {
        Self::new(GaussianProcess::load_json(path)?)
    }

    fn from_model(model: Model) -> Result<Self, GpError> {
        let gp = model.gp();
        if gp.input_dim() != 3 {
            return Err(GpError::Dimension {
                field: "GP inputs (expected [qx, qy, t_w])".into(),
                expected: 3,
                got: gp.input_dim(),
            });
        }
        let period_secs = gp
            .input_period()
            .filter(|p| p.dim == 2)
            .map_or(DEFAULT_PERIOD_SECS, |p| p.period);
        let workspace = gp.workspace(&[0, 1])?;
        Ok(Self {
            inner: RefCell::new(Inner {
                model,
                workspace,
                pending: Vec::new(),
            }),
            period_secs,
        })
    }

    /// A copy of the current GP (e.g. to save it).
    #[must_use]
    pub fn gp(&self) -> GaussianProcess {
        self.inner.borrow().model.gp().clone()
    }

    /// The number of training points the map is conditioned on.
    #[must_use]
    pub fn len(&self) -> usize {
        self.inner.borrow().model.gp().len()
    }

    /// `true` if the map has no training points.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The bounding box `(lower, upper)` of the training positions `q`.
    #[must_use]
    pub fn data_box(&self) -> ([f64; 2], [f64; 2]) {
        let inner = self.inner.borrow();
        let gp = inner.model.gp();
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for a in gp.inputs().chunks_exact(3) {
            for i in 0..2 {
                lo[i] = lo[i].min(a[i]);
                hi[i] = hi[i].max(a[i]);
            }
        }
        (lo, hi)
    }

    /// Queues a measurement `f_w = y` at `(q, t_wave)` for the next
    /// [`GpMap::recondition`] (online mode; ignored by a fixed map).
    pub fn observe(&self, q: [f64; 2], t_wave: f64, y: f64) {
        let mut inner = self.inner.borrow_mut();
        if matches!(inner.model, Model::Online(_)) {
            let t_w = t_wave.rem_euclid(self.period_secs);
            inner.pending.push(([q[0], q[1], t_w], y));
        }
    }

    /// Adds the queued measurements to the sliding window and re-conditions; returns how
    /// many were added.
    ///
    /// # Errors
    /// A measurement the GP rejects (non-finite, or a factorisation that fails even
    /// with jitter); the ones before it are kept.
    pub fn recondition(&self) -> Result<usize, GpError> {
        let mut inner = self.inner.borrow_mut();
        let pending = std::mem::take(&mut inner.pending);
        let Model::Online(online) = &mut inner.model else {
            return Ok(0);
        };
        for (a, y) in &pending {
            online.push(a, *y)?;
        }
        Ok(pending.len())
    }

    fn query(&self, q: [f64; 2], t_wave: f64, variance: bool) -> MapValue {
        let mut guard = self.inner.borrow_mut();
        let Inner {
            model, workspace, ..
        } = &mut *guard;
        let a = [q[0], q[1], t_wave];
        let gp = model.gp();
        let pack = |value: f64, g: &[f64], h: &[f64]| MapValue {
            value,
            gradient: [g[0], g[1]],
            hessian: [[h[0], h[1]], [h[2], h[3]]],
        };
        let nan = MapValue {
            value: f64::NAN,
            ..MapValue::default()
        };
        if variance {
            match gp.posterior_derivatives(&a, workspace) {
                Ok(d) => pack(d.variance.value, d.variance.gradient, d.variance.hessian),
                Err(_) => nan,
            }
        } else {
            match gp.mean_derivatives(&a, workspace) {
                Ok(d) => pack(d.value, d.gradient, d.hessian),
                // A non-finite query: the NaN reaches the solver, which reports a numerical
                // failure, and the agent falls back to a safe action.
                Err(_) => nan,
            }
        }
    }
}

impl TiltMap for GpMap {
    fn eval(&self, q: [f64; 2], t_wave: f64) -> MapValue {
        self.query(q, t_wave, false)
    }

    fn variance(&self, q: [f64; 2], t_wave: f64) -> MapValue {
        self.query(q, t_wave, true)
    }

    fn period_secs(&self) -> f64 {
        self.period_secs
    }

    /// Counted in online mode only (the window's points, including the prior's first
    /// ones it started from): a training input `a_i = [qx, qy, t_w]` counts when
    /// `|q_i − q| ≤ r` and `(t_w,i − t_from) mod T_w ≤ t_to − t_from`.
    fn samples_near(&self, q: [f64; 2], radius_m: f64, t_wave_window: [f64; 2]) -> Option<usize> {
        let inner = self.inner.borrow();
        let Model::Online(online) = &inner.model else {
            return None;
        };
        let [from, to] = t_wave_window;
        let span = to - from;
        let count = online
            .gp()
            .inputs()
            .chunks_exact(3)
            .filter(|a| {
                (a[0] - q[0]).hypot(a[1] - q[1]) <= radius_m
                    && (a[2] - from).rem_euclid(self.period_secs) <= span
            })
            .count();
        Some(count)
    }

    fn spec(&self) -> Option<super::MapSpec> {
        let inner = self.inner.borrow();
        let gp = inner.model.gp();
        Some(super::MapSpec::Gp {
            model: gp::ModelFile::from_gp(gp),
            jitter: gp.jitter(),
            period_secs: self.period_secs,
        })
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact values by construction
mod tests {
    use super::*;
    use crate::tilt::WaveModel;
    use gp::{Dataset, InputPeriod, Kernel, PriorMean};

    fn wave_gp(n: usize) -> GaussianProcess {
        let wave = WaveModel::harsh();
        let x = gp::latin_hypercube(n, &[-0.5, -0.5, 0.0], &[0.5, 0.5, 2.0], 7).unwrap();
        let inputs: Vec<Vec<f64>> = x.chunks_exact(3).map(<[f64]>::to_vec).collect();
        let targets: Vec<f64> = inputs
            .iter()
            .map(|a| wave.eval([a[0], a[1]], a[2]).value)
            .collect();
        let data = Dataset::new(&inputs, &targets).unwrap();
        GaussianProcess::builder(Kernel::se_ard(0.05, &[0.4, 1.0, 0.25]), data)
            .noise_variance(1e-6)
            .prior_mean(PriorMean::DataMean)
            .input_period(Some(InputPeriod {
                dim: 2,
                period: 2.0,
            }))
            .build()
            .unwrap()
    }

    #[test]
    fn mean_and_variance_derivatives_match_finite_differences() {
        let map = GpMap::new(wave_gp(40)).unwrap();
        assert_eq!(map.period_secs(), 2.0);
        let h = 1e-5;
        for (q, t) in [([0.1, 0.2], 0.3), ([-0.3, 0.05], 1.7)] {
            for var in [false, true] {
                let f = |q: [f64; 2]| {
                    if var {
                        map.variance(q, t)
                    } else {
                        map.eval(q, t)
                    }
                };
                let v = f(q);
                for i in 0..2 {
                    let mut qp = q;
                    let mut qm = q;
                    qp[i] += h;
                    qm[i] -= h;
                    let (fp, fm) = (f(qp), f(qm));
                    let g = (fp.value - fm.value) / (2.0 * h);
                    let scale = 1e-6 + v.gradient[i].abs();
                    assert!(
                        (g - v.gradient[i]).abs() < 1e-5 * scale.max(1e-3),
                        "{var} {g}"
                    );
                    for j in 0..2 {
                        let hij = (fp.gradient[j] - fm.gradient[j]) / (2.0 * h);
                        let scale = 1e-3 + v.hessian[i][j].abs();
                        assert!((hij - v.hessian[i][j]).abs() < 1e-4 * scale, "{var} {hij}");
                    }
                }
            }
        }
    }

    #[test]
    fn online_map_learns_from_observations() {
        let wave = WaveModel::harsh();
        let map = GpMap::online(wave_gp(5), 60).unwrap();
        let q = [0.2, 0.0];
        let before = (map.eval(q, 0.6).value - wave.eval(q, 0.6).value).abs();
        for i in 0..50 {
            let t = 0.04 * i as f64;
            let qi = [0.2 + 0.01 * (i % 5) as f64, 0.0];
            map.observe(qi, t, wave.eval(qi, t).value);
        }
        assert_eq!(map.recondition().unwrap(), 50);
        assert_eq!(map.len(), 55);
        let after = (map.eval(q, 0.6).value - wave.eval(q, 0.6).value).abs();
        assert!(after < 0.2 * before, "{before} -> {after}");
        // A fixed map ignores observations.
        let fixed = GpMap::new(wave_gp(5)).unwrap();
        fixed.observe(q, 0.1, 0.3);
        assert_eq!(fixed.recondition().unwrap(), 0);
    }

    #[test]
    fn rejects_a_gp_over_the_wrong_inputs() {
        let data = Dataset::new(&[vec![0.0, 0.0], vec![1.0, 0.5]], &[0.3, 0.1]).unwrap();
        let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0, 1.0]), data)
            .build()
            .unwrap();
        let err = GpMap::new(gp).unwrap_err();
        assert!(err.to_string().contains("qx, qy, t_w"), "{err}");
    }
}
