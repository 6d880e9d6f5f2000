//! The two agents' optimal-control problems (MODEL.md §5): each optimises its trajectory and an
//! artificial goal, given the last goal received from the other agent.
//!
//! Quadratic terms `(a − b)ᵀ W (a − b)` with diagonal `W` are written as least-squares
//! residuals `r = √(2W)(a − b)`, so that `½‖r‖²` is the model's term and the solver's
//! Gauss-Newton Hessian is exact for them.

pub mod multirotor;
pub mod platform;
pub mod usv_platform;

pub use multirotor::{MultirotorOcp, MultirotorWeights};
pub use platform::{CarrierOcp, PlatformOcp, PlatformWeights};
pub use usv_platform::{UsvPlatformOcp, UsvPlatformWeights};

use crate::tilt::{MapValue, TiltMap};

/// `r_i = √(2 w_i) (a_i − b_i)`.
pub(crate) fn weighted<T: solver::Scalar>(w: &[f64], a: &[T], b: &[T], r: &mut [T]) {
    for i in 0..w.len() {
        r[i] = (a[i] - b[i]) * (2.0 * w[i]).sqrt();
    }
}

/// The platform's map cost `N_w (λ_w mean_j μ + λ_v mean_j σ²)` at the goal `q`, with its
/// gradient and Hessian in `q` (zero without a map); the one implementation behind
/// [`PlatformOcp::map_cost`] on every carrier.
pub(crate) fn map_cost(
    map: Option<&dyn TiltMap>,
    lambda_w: f64,
    lambda_v: f64,
    n_w: usize,
    q: [f64; 2],
) -> MapValue {
    let mut total = MapValue::default();
    if let Some(map) = map {
        let n = n_w as f64;
        if lambda_w != 0.0 {
            total = total.add_scaled(lambda_w * n, &map.period_mean(q, n_w));
        }
        if lambda_v != 0.0 {
            let var = map.period_mean_variance(q, n_w);
            total = total.add_scaled(lambda_v * n, &var);
        }
    }
    total
}

/// The map cost as a term of the goal `p`: [`map_cost`] evaluated in `f64` at the current
/// goal `q0 = re(p)` and entered through its second-order Taylor model
/// ([`MapValue::taylor`]), so the solver's dual numbers get its exact gradient and Hessian.
pub(crate) fn map_term<T: solver::Scalar>(
    map: Option<&dyn TiltMap>,
    lambda_w: f64,
    lambda_v: f64,
    n_w: usize,
    p: &[T],
) -> T {
    if map.is_none() || (lambda_w == 0.0 && lambda_v == 0.0) {
        return T::zero();
    }
    let q0 = [p[0].re(), p[1].re()];
    map_cost(map, lambda_w, lambda_v, n_w, q0).taylor(q0, p)
}
