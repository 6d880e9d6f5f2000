//! The two agents' optimal-control problems (SPEC 7): each optimises its trajectory and an
//! artificial goal, given the last goal received from the other agent.
//!
//! Quadratic terms `(a − b)ᵀ W (a − b)` with diagonal `W` are written as least-squares
//! residuals `r = √(2W)(a − b)`, so that `½‖r‖²` is the SPEC's term and the solver's
//! Gauss-Newton Hessian is exact for them.

pub mod multirotor;
pub mod platform;

pub use multirotor::{MultirotorOcp, MultirotorWeights};
pub use platform::{PlatformOcp, PlatformWeights};

/// `r_i = √(2 w_i) (a_i − b_i)`.
pub(crate) fn weighted<T: solver::Scalar>(w: &[f64], a: &[T], b: &[T], r: &mut [T]) {
    for i in 0..w.len() {
        r[i] = (a[i] - b[i]) * (2.0 * w[i]).sqrt();
    }
}
