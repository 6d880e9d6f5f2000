//! Discretisation of continuous dynamics `ẋ = f_c(x, u, p)`, written once for every scalar
//! type so that the MPC (dual numbers) and the simulator (`f64`) share one model.

use crate::problem::Scalar;

/// Fixed maximum state dimension of the discretisers' stack buffers.
pub const MAX_NX: usize = 32;

/// One explicit fourth-order Runge-Kutta step of length `dt_secs`:
///
/// ```text
/// k1 = f(x), k2 = f(x + h/2 k1), k3 = f(x + h/2 k2), k4 = f(x + h k3),
/// x⁺ = x + h/6 (k1 + 2 k2 + 2 k3 + k4)
/// ```
///
/// `f(x, xdot)` writes the time derivative at `x` (inputs are closed over). `x.len()` must
/// not exceed [`MAX_NX`]; longer states are a programming error and are truncated to it by
/// the caller's slices (debug builds assert).
///
/// ```
/// use dmpc_solver::discretize::rk4_step;
/// // ẋ = -x: one step of 0.1 s from 1.0 approximates exp(-0.1) to 1e-7.
/// let mut out = [0.0];
/// rk4_step(&[1.0_f64], 0.1, |x, xd| xd[0] = -x[0], &mut out);
/// assert!((out[0] - (-0.1_f64).exp()).abs() < 1e-7);
/// ```
pub fn rk4_step<T: Scalar>(x: &[T], dt_secs: f64, f: impl FnMut(&[T], &mut [T]), x_next: &mut [T]) {
    rk4_step_n::<T, MAX_NX>(x, dt_secs, f, x_next);
}

/// [`rk4_step`] with stack buffers of `CAP` states: for models whose state is longer than
/// [`MAX_NX`] (the hanging chain of [`crate::standard`]), or shorter, to keep dual-number
/// buffers small. `x.len()` must not exceed `CAP` (debug builds assert; release builds
/// integrate the first `CAP` entries).
pub fn rk4_step_n<T: Scalar, const CAP: usize>(
    x: &[T],
    dt_secs: f64,
    mut f: impl FnMut(&[T], &mut [T]),
    x_next: &mut [T],
) {
    let n = x.len().min(CAP);
    debug_assert!(x.len() <= CAP, "rk4_step: state longer than its buffers");
    let zero = T::zero();
    let h = T::from(dt_secs);
    let half = T::from(0.5 * dt_secs);
    let mut k = [zero; CAP];
    let mut acc = [zero; CAP];
    let mut tmp = [zero; CAP];
    f(&x[..n], &mut k[..n]);
    for i in 0..n {
        acc[i] = k[i];
        tmp[i] = x[i] + half * k[i];
    }
    f(&tmp[..n], &mut k[..n]);
    for i in 0..n {
        acc[i] += k[i] * 2.0;
        tmp[i] = x[i] + half * k[i];
    }
    f(&tmp[..n], &mut k[..n]);
    for i in 0..n {
        acc[i] += k[i] * 2.0;
        tmp[i] = x[i] + h * k[i];
    }
    f(&tmp[..n], &mut k[..n]);
    for i in 0..n {
        acc[i] += k[i];
        x_next[i] = x[i] + h * acc[i] / 6.0;
    }
}

/// One explicit Euler step `x⁺ = x + h f(x)`.
pub fn euler_step<T: Scalar>(
    x: &[T],
    dt_secs: f64,
    mut f: impl FnMut(&[T], &mut [T]),
    x_next: &mut [T],
) {
    let n = x.len().min(MAX_NX);
    let mut k = [T::zero(); MAX_NX];
    f(&x[..n], &mut k[..n]);
    for i in 0..n {
        x_next[i] = x[i] + k[i] * dt_secs;
    }
}
