//! The platform's OCP (MODEL.md §5) on the surface vessel ([`Usv`]) instead of the unicycle:
//! horizon `N_s`, step `δ_s`, goal `g^s ∈ R²`, the same cost as
//! [`PlatformOcp`](super::PlatformOcp):
//!
//! ```text
//! J^s = Σ_{k=1..N} (q_k − g^s)ᵀQ_s(q_k − g^s) + τ_{k−1}ᵀR_s τ_{k−1}
//!     + (g^s − g^m_xy)ᵀ W_s (g^s − g^m_xy)
//!     + λ_w Σ_{j<N_w} μ([g^s, t_j]) + λ_v Σ_{j<N_w} σ²([g^s, t_j])
//! ```
//!
//! with `q_k = [x_n, y_n]` of the state `[x_n, y_n, ψ, u, v, r]`, the input
//! `τ = [X, N]` (surge force, yaw moment) and `t_j = T_w j / N_w`. The map terms are the
//! shared `mpc::map_cost` through [`MapValue::taylor`](crate::tilt::MapValue::taylor).
//! The dynamics are one RK4 step of [`Usv::step`] per interval; their derivatives come
//! from the solver's dual numbers (no closed form). The OCP itself is the one generic
//! [`CarrierOcp`]; this module gives the vessel's defaults, weights and checks.
//!
//! Parameters `θ = [g^m_x, g^m_y]`: the multirotor's last goal.

use super::{CarrierOcp, PlatformWeights};
use crate::models::usv::{NU, NX, Usv, UsvError};

/// Number of goal variables.
pub const NP: usize = 2;
/// Width of a stage's variables `(x, τ, g^s)`.
pub const NZ: usize = NX + NU + NP;

/// Diagonal weights of the vessel's platform OCP.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UsvPlatformWeights {
    /// Position tracking `Q_s`, m⁻².
    pub q: [f64; 2],
    /// Input `R_s` on `[X, N]`, N⁻² and (N·m)⁻².
    pub r: [f64; NU],
    /// Goal coupling `W_s`, m⁻².
    pub w: [f64; NP],
}

impl Default for UsvPlatformWeights {
    /// `Q_s`, `W_s` as the unicycle's (MODEL.md §5.4: diag(10, 10), diag(100, 100)); `R_s`
    /// carried over from the unicycle's diag(1, 0.01) on `[v, ω]` to forces through the
    /// Otter's linear damping (a steady surge speed `u` takes `X = −X_u u`, a slow steady
    /// turn `r` takes `N = −N_r r`), with the surge weight raised tenfold:
    /// `R_s = diag(10/X_u², 0.01/N_r²)` = diag(10/77.55², 0.01/42.65²) ≈
    /// diag(1.7e-3, 5.5e-6).
    ///
    /// Why tenfold: unlike the unicycle the vessel coasts (surge time constant
    /// `M_11/|X_u|` = 1.1 s) and turns slowly (`|r| ≲ 0.25 rad/s` at the yaw-moment
    /// bound), and a position-only cost over a 2 s horizon with the plain scaling (1.7e-4)
    /// spirals round the goal (from (1, 1), heading 0, still 0.11 m away after 30 s).
    /// Measured in closed loop (solve every 0.1 s, 1 ms RK4 plant) with these weights:
    /// within 0.1 m of a goal at the origin after 11.0 s from (1, 1), and 8.5-19 s from
    /// the six Experiment 2 starts (±1, ±1), (±1, 0) at heading 0 (19 s from (−1, ±1));
    /// from (1, 1) a surge weight of 3.4e-3 takes 18 s, 8e-4 11 s, and a yaw weight of
    /// 5.5e-5 or more stalls the turn (MODEL.md §5.4 saw the same with the unicycle's).
    fn default() -> Self {
        Self {
            q: [10.0, 10.0],
            r: [1.7e-3, 5.5e-6],
            w: [100.0, 100.0],
        }
    }
}

impl From<UsvPlatformWeights> for PlatformWeights {
    fn from(w: UsvPlatformWeights) -> Self {
        Self {
            q: w.q,
            r: w.r,
            w: w.w,
        }
    }
}

/// A parameter of [`UsvPlatformOcp`] that cannot define an OCP; each names its field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum UsvPlatformError {
    /// The vessel's parameters.
    #[error(transparent)]
    Model(#[from] UsvError),
    /// A weight, step or map weight is NaN, infinite or negative (the step: not positive).
    #[error("usv platform OCP: `{field}` must be finite and non-negative (dt_secs: positive)")]
    Invalid {
        /// The field.
        field: &'static str,
    },
    /// The horizon or `N_w` is zero.
    #[error("usv platform OCP: `{field}` must be at least 1")]
    Empty {
        /// The field.
        field: &'static str,
    },
    /// A goal bound is NaN or the lower exceeds the upper.
    #[error("usv platform OCP: `goal_lb` must not exceed `goal_ub`")]
    GoalBox,
}

/// The platform's OCP on the surface vessel: the one [`CarrierOcp`] on the [`Usv`].
pub type UsvPlatformOcp = CarrierOcp<Usv>;

impl Default for CarrierOcp<Usv> {
    /// The Otter, `N_s = 20`, `δ_s = 0.1 s` (MODEL.md §5's defaults), no map, the arena as the
    /// goal box.
    fn default() -> Self {
        let model = Usv::default();
        let a = model.arena_half_width_m;
        Self {
            model,
            horizon: 20,
            dt_secs: 0.1,
            weights: UsvPlatformWeights::default().into(),
            map: None,
            lambda_w: 0.0,
            lambda_v: 0.0,
            n_w: 10,
            goal_lb: [-a, -a],
            goal_ub: [a, a],
            heading: None,
        }
    }
}

impl CarrierOcp<Usv> {
    /// Checks the model ([`Usv::validate`]), the weights and `λ` (finite, ≥ 0), the step
    /// (> 0), the horizon and `N_w` (≥ 1) and the goal box (`lb ≤ ub`).
    ///
    /// # Errors
    /// The first [`UsvPlatformError`] found.
    pub fn validate(&self) -> Result<(), UsvPlatformError> {
        self.model.validate()?;
        let w = &self.weights;
        let values = [
            ("weights.q", w.q[0]),
            ("weights.q", w.q[1]),
            ("weights.r", w.r[0]),
            ("weights.r", w.r[1]),
            ("weights.w", w.w[0]),
            ("weights.w", w.w[1]),
            ("lambda_w", self.lambda_w),
            ("lambda_v", self.lambda_v),
        ];
        for (field, v) in values {
            if !(v.is_finite() && v >= 0.0) {
                return Err(UsvPlatformError::Invalid { field });
            }
        }
        if !(self.dt_secs.is_finite() && self.dt_secs > 0.0) {
            return Err(UsvPlatformError::Invalid { field: "dt_secs" });
        }
        if self.horizon == 0 {
            return Err(UsvPlatformError::Empty { field: "horizon" });
        }
        if self.n_w == 0 {
            return Err(UsvPlatformError::Empty { field: "n_w" });
        }
        if (0..NP).any(|i| {
            self.goal_lb[i]
                .partial_cmp(&self.goal_ub[i])
                .is_none_or(|o| o.is_gt())
        }) {
            return Err(UsvPlatformError::GoalBox);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use solver::fd::check_stage;
    use solver::functions::{HessianRequest, StageEval};
    use solver::{AutoDiff, HessianMode, OcpFunctions, Settings, Solver, Stage, Status};

    fn solver_for(ocp: UsvPlatformOcp) -> Solver<AutoDiff<UsvPlatformOcp, NZ>> {
        // As `PlatformAgent::new` builds the vessel's: Gauss-Newton then exact (a
        // real-time iteration is one Gauss-Newton step), converged SQP.
        let bounds = ocp.bounds();
        let settings = Settings {
            hessian: HessianMode::Hybrid,
            max_iter: 100,
            tol: 1e-8,
            ..Settings::default()
        };
        let funcs = AutoDiff::new(ocp).expect("width");
        Solver::new(funcs, &bounds, settings).expect("solver")
    }

    /// The default OCP, and one with the heading term of a sea on it.
    fn with_and_without_heading() -> [UsvPlatformOcp; 2] {
        let mut sea = crate::sea::SeaConfig::default();
        sea.state.significant_height_m = 0.3;
        let deck = crate::sea::Deck::build(&sea, 3).expect("sea");
        let map = crate::sea::heading::HeadingMap::fit(&deck, [0.0; 2], 0.34, 16)
            .expect("order")
            .expect("a sea has a heading map");
        let heading = Some(super::super::platform::HeadingTerm {
            map: std::rc::Rc::new(map),
            lambda: 800.0,
        });
        [
            UsvPlatformOcp::default(),
            UsvPlatformOcp {
                heading,
                ..UsvPlatformOcp::default()
            },
        ]
    }

    #[test]
    fn ocp_derivatives_match_finite_differences() {
        for ocp in with_and_without_heading() {
            derivatives_match_finite_differences(ocp);
        }
    }

    fn derivatives_match_finite_differences(ocp: UsvPlatformOcp) {
        let mut funcs = AutoDiff::<_, NZ>::new(ocp).expect("width");
        let dims = funcs.dims();
        let param = [0.2, -0.3];
        let points: [[f64; NZ]; 3] = [
            // Away from u = 0 and r = 0, where `|u|u` and `|r|r` have a kink in their
            // second derivative (one-sided in dual numbers, averaged by differences).
            [1.0, 1.0, 0.0, 0.05, 0.0, 0.07, 0.0, 0.0, 0.5, 0.5],
            [0.3, -0.7, 2.1, 0.8, -0.2, 0.4, 90.0, -20.0, -0.4, 0.9],
            [-1.2, 0.4, -1.0, -0.5, 0.3, -0.6, -30.0, 35.0, 0.1, -0.2],
        ];
        let lambda = [0.7, -1.3, 2.0, -0.4, 1.1, 0.9];
        for z in points {
            for stage in [
                Stage::Path(0),
                Stage::Path(7),
                Stage::Terminal,
                Stage::Global,
            ] {
                let report =
                    check_stage(&mut funcs, stage, &z, &param, &lambda, &[]).expect("evaluates");
                let mut e = StageEval::for_stage(&dims, stage);
                let req = HessianRequest {
                    mode: HessianMode::Exact,
                    lambda: &lambda,
                    nu: &[],
                };
                funcs
                    .derivatives(stage, &z, &param, req, &mut e)
                    .expect("derivatives");
                let scale = 1.0
                    + e.hess
                        .iter()
                        .chain(&e.jac_f)
                        .chain(&e.grad)
                        .fold(0.0_f64, |m, v| m.max(v.abs()));
                assert!(report.max() <= 1e-6 * scale, "{stage:?}: {report:?}");
            }
        }
    }

    #[test]
    fn one_solve_from_rest_converges_toward_the_goal() {
        let ocp = UsvPlatformOcp::default();
        let (q, w, n) = (ocp.weights.q[0], ocp.weights.w[0], ocp.horizon);
        let mut s = solver_for(ocp);
        let x0 = [1.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        let theta = [0.0, 0.0];
        let sol = s.solve(&x0, &theta).expect("solves").clone();
        assert_eq!(sol.status, Status::Converged, "{sol:?}");
        assert!(sol.kkt_residual <= 1e-8, "{}", sol.kkt_residual);
        // The goal's stationarity (its box inactive): W (g − θ) + Σ_{k≥1} Q (g − q_k) = 0,
        // i.e. g = (W θ + Q Σ q_k) / (W + N Q): between the trajectory and θ.
        for i in 0..2 {
            let sum: f64 = (1..=n).map(|k| sol.state(k)[i]).sum();
            let want = (w * theta[i] + q * sum) / (w + n as f64 * q);
            assert!(
                (sol.p[i] - want).abs() < 1e-6,
                "goal {i}: {} vs {want}",
                sol.p[i]
            );
            assert!(
                sol.p[i] > -1e-9 && sol.p[i] < 1.0,
                "goal {i} = {}",
                sol.p[i]
            );
        }
        // The trajectory heads for the goal.
        let dist = |x: &[f64]| (x[0] - sol.p[0]).hypot(x[1] - sol.p[1]);
        let (d0, dn) = (dist(sol.state(0)), dist(sol.state(n)));
        assert!(dn < 0.8 * d0, "{d0} -> {dn}");
        let (lb, ub) = UsvPlatformOcp::default().model.input_bounds();
        for k in 0..n {
            for j in 0..NU {
                let u = sol.input(k)[j];
                assert!(u >= lb[j] - 1e-6 && u <= ub[j] + 1e-6, "u_{k}[{j}] = {u}");
            }
        }
    }

    /// Closed loop from rest at (1, 1), heading 0, toward θ = (0, 0): solve every 0.1 s,
    /// hold the first input over 100 RK4 steps of 1 ms, for `secs`. Returns the first
    /// time within 0.1 m of θ, the final state, the largest SQP iteration count and the
    /// largest bound violation of an applied input.
    fn park(ocp: UsvPlatformOcp, x0: [f64; NX], secs: f64) -> (Option<f64>, [f64; NX], usize, f64) {
        let model = ocp.model.clone();
        let (lb, ub) = model.input_bounds();
        let mut s = solver_for(ocp);
        let theta = [0.0, 0.0];
        let mut x = x0;
        let (mut arrived, mut max_iter, mut violation) = (None, 0, 0.0_f64);
        for period in 0..(secs / 0.1).round() as usize {
            let sol = s.solve(&x, &theta).expect("solves");
            assert!(
                sol.status.is_converged(),
                "period {period}: {:?}",
                sol.status
            );
            max_iter = max_iter.max(sol.iterations);
            let tau = [sol.input(0)[0], sol.input(0)[1]];
            for j in 0..NU {
                violation = violation.max(lb[j] - tau[j]).max(tau[j] - ub[j]);
            }
            for _ in 0..100 {
                let mut xn = [0.0; NX];
                model.step(&x, &tau, 1e-3, &mut xn);
                x = xn;
            }
            let t = 0.1 * (period + 1) as f64;
            if arrived.is_none() && x[0].hypot(x[1]) <= 0.1 {
                arrived = Some(t);
            }
        }
        (arrived, x, max_iter, violation)
    }

    #[test]
    fn closed_loop_parks_at_the_goal() {
        // The required start (1, 1) first, then the other Experiment 2 starts (MODEL.md §9).
        for start in [
            [1.0, 1.0],
            [1.0, -1.0],
            [-1.0, 1.0],
            [-1.0, -1.0],
            [1.0, 0.0],
            [-1.0, 0.0],
        ] {
            let x0 = [start[0], start[1], 0.0, 0.0, 0.0, 0.0];
            let (arrived, x, max_iter, violation) = park(UsvPlatformOcp::default(), x0, 25.0);
            let t = arrived.unwrap_or(f64::INFINITY);
            eprintln!(
                "usv from {start:?}: within 0.1 m after {t:.1} s; at 25 s {:.4} m off, \
                 max SQP iterations {max_iter}",
                x[0].hypot(x[1])
            );
            assert!(t <= 20.0, "from {start:?}: {t}");
            assert!(x[0].hypot(x[1]) <= 0.1, "stays: {x:?}");
            assert!(violation <= 1e-6, "input bounds violated by {violation}");
        }
    }

    #[test]
    fn validate_names_the_bad_field() {
        assert_eq!(UsvPlatformOcp::default().validate(), Ok(()));
        let mut o = UsvPlatformOcp::default();
        o.weights.r[1] = f64::NAN;
        assert_eq!(
            o.validate(),
            Err(UsvPlatformError::Invalid { field: "weights.r" })
        );
        let o = UsvPlatformOcp {
            dt_secs: 0.0,
            ..Default::default()
        };
        assert_eq!(
            o.validate(),
            Err(UsvPlatformError::Invalid { field: "dt_secs" })
        );
        let mut o = UsvPlatformOcp::default();
        o.model.mass_kg = -1.0;
        assert_eq!(
            o.validate(),
            Err(UsvPlatformError::Model(UsvError::NonPositive {
                field: "mass_kg"
            }))
        );
        let mut o = UsvPlatformOcp::default();
        o.goal_lb[0] = 2.0;
        assert_eq!(o.validate(), Err(UsvPlatformError::GoalBox));
    }
}
