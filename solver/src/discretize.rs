//! Discretisation of continuous dynamics `ẋ = f_c(x, u, p)`, written once for every scalar
//! type so that the MPC (dual numbers) and the simulator (`f64`) share one model.
//!
//! The steps work on fixed-size states `[T; N]`, so a state can neither be longer than the
//! buffers nor leave part of `x_next` unwritten; [`rk4_step_slice`] is the entry point for
//! the slices of [`crate::OcpModel`], and refuses any slice that is not `N` long with a
//! [`StateLengthError`] ([`rk4_step_or_nan`]: with an all-NaN `x_next`, for `dynamics`,
//! which has no error path).

use crate::error::StateLengthError;
use crate::problem::Scalar;

/// One explicit fourth-order Runge-Kutta step of length `h = dt_secs`:
///
/// ```text
/// k1 = f(x), k2 = f(x + h/2 k1), k3 = f(x + h/2 k2), k4 = f(x + h k3),
/// x⁺ = x + h/6 (k1 + 2 k2 + 2 k3 + k4)
/// ```
///
/// `f(x, xdot)` writes the time derivative at `x` (inputs are closed over); it receives
/// `N`-long slices.
///
/// ```
/// use dmpc_solver::discretize::rk4_step;
/// // ẋ = -x: one step of 0.1 s from 1.0 approximates exp(-0.1) to 1e-7.
/// let mut out = [0.0];
/// rk4_step(&[1.0_f64], 0.1, |x, xd| xd[0] = -x[0], &mut out);
/// assert!((out[0] - (-0.1_f64).exp()).abs() < 1e-7);
/// ```
pub fn rk4_step<T: Scalar, const N: usize>(
    x: &[T; N],
    dt_secs: f64,
    mut f: impl FnMut(&[T], &mut [T]),
    x_next: &mut [T; N],
) {
    let zero = T::zero();
    let h = T::from(dt_secs);
    let half = T::from(0.5 * dt_secs);
    let mut k = [zero; N];
    let mut acc = [zero; N];
    let mut tmp = [zero; N];
    f(x, &mut k);
    for i in 0..N {
        acc[i] = k[i];
        tmp[i] = x[i] + half * k[i];
    }
    f(&tmp, &mut k);
    for i in 0..N {
        acc[i] += k[i] * 2.0;
        tmp[i] = x[i] + half * k[i];
    }
    f(&tmp, &mut k);
    for i in 0..N {
        acc[i] += k[i] * 2.0;
        tmp[i] = x[i] + h * k[i];
    }
    f(&tmp, &mut k);
    for i in 0..N {
        acc[i] += k[i];
        x_next[i] = x[i] + h * acc[i] / 6.0;
    }
}

/// [`rk4_step`] on slices, for a model of state dimension `N` behind the slice interface of
/// [`crate::OcpModel`].
///
/// # Errors
/// [`StateLengthError`] unless `x` and `x_next` are both exactly `N` long; `x_next` is then
/// left as it was.
///
/// ```
/// use dmpc_solver::discretize::rk4_step_slice;
/// let mut out = [0.0; 3];
/// // A 3-long state for a 2-state model is refused, not truncated.
/// assert!(rk4_step_slice::<f64, 2>(&[1.0; 3], 0.1, |x, xd| xd.copy_from_slice(x), &mut out).is_err());
/// assert_eq!(out, [0.0; 3]);
/// ```
pub fn rk4_step_slice<T: Scalar, const N: usize>(
    x: &[T],
    dt_secs: f64,
    f: impl FnMut(&[T], &mut [T]),
    x_next: &mut [T],
) -> Result<(), StateLengthError> {
    let error = StateLengthError {
        state: x.len(),
        next: x_next.len(),
        expected: N,
    };
    let (Ok(x), Ok(x_next)) = (<&[T; N]>::try_from(x), <&mut [T; N]>::try_from(x_next)) else {
        return Err(error);
    };
    rk4_step(x, dt_secs, f, x_next);
    Ok(())
}

/// [`rk4_step_slice`] for a model's [`crate::OcpModel::dynamics`], which has no error
/// path: on a [`StateLengthError`] `x_next` is all NaN, so the wrong-length call surfaces as
/// a non-finite evaluation (the solver's [`crate::EvalError`]) instead of a partial step.
pub fn rk4_step_or_nan<T: Scalar, const N: usize>(
    x: &[T],
    dt_secs: f64,
    f: impl FnMut(&[T], &mut [T]),
    x_next: &mut [T],
) {
    if rk4_step_slice::<T, N>(x, dt_secs, f, x_next).is_err() {
        x_next.fill(T::from(f64::NAN));
    }
}

/// One explicit Euler step `x⁺ = x + h f(x)`, `h = dt_secs`.
pub fn euler_step<T: Scalar, const N: usize>(
    x: &[T; N],
    dt_secs: f64,
    mut f: impl FnMut(&[T], &mut [T]),
    x_next: &mut [T; N],
) {
    let mut k = [T::zero(); N];
    f(x, &mut k);
    for i in 0..N {
        x_next[i] = x[i] + k[i] * dt_secs;
    }
}

// The comparisons are exact on purpose: an untouched buffer, and the same arithmetic on an
// array and on a slice.
#[cfg(test)]
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    /// `ẋ = A x` with `A = [[0, 1], [−1, 0]]` (a rotation): one RK4 step is the degree-4
    /// Taylor polynomial of `exp(hA)`, `x⁺ = [c x₀ + s x₁, −s x₀ + c x₁]` with
    /// `c = 1 − h²/2 + h⁴/24`, `s = h − h³/6`.
    fn rotation(x: &[f64], xd: &mut [f64]) {
        xd[0] = x[1];
        xd[1] = -x[0];
    }

    #[test]
    fn rk4_is_the_fourth_order_taylor_polynomial_of_a_linear_flow() {
        let h = 0.3_f64;
        let (c, s) = (1.0 - h * h / 2.0 + h.powi(4) / 24.0, h - h.powi(3) / 6.0);
        let x = [0.7, -0.2];
        let mut out = [f64::NAN; 2];
        rk4_step(&x, h, rotation, &mut out);
        assert!((out[0] - (c * x[0] + s * x[1])).abs() < 1e-15, "{out:?}");
        assert!((out[1] - (-s * x[0] + c * x[1])).abs() < 1e-15, "{out:?}");
    }

    #[test]
    fn slices_of_the_model_length_step_like_arrays() {
        let mut by_array = [0.0; 2];
        rk4_step(&[0.7, -0.2], 0.3, rotation, &mut by_array);
        let mut by_slice = vec![0.0; 2];
        assert_eq!(
            rk4_step_slice::<f64, 2>(&[0.7, -0.2], 0.3, rotation, &mut by_slice),
            Ok(())
        );
        assert_eq!(by_slice, by_array);
    }

    /// A state longer than the model's (or an `x_next` of another length) is refused and
    /// `x_next` keeps every entry it had, instead of a step of the first `N` entries with
    /// the rest left unwritten.
    #[test]
    fn a_state_of_the_wrong_length_is_refused_and_x_next_untouched() {
        let mut out = [9.0; 3];
        let err = rk4_step_slice::<f64, 2>(&[0.7, -0.2, 0.5], 0.3, rotation, &mut out);
        assert_eq!(
            err,
            Err(StateLengthError {
                state: 3,
                next: 3,
                expected: 2
            })
        );
        assert_eq!(out, [9.0; 3]);
        let mut short = [9.0; 1];
        assert!(rk4_step_slice::<f64, 2>(&[0.7, -0.2], 0.3, rotation, &mut short).is_err());
        assert_eq!(short, [9.0]);
    }

    #[test]
    fn a_model_step_of_the_wrong_length_is_all_nan() {
        let mut out = [9.0; 3];
        rk4_step_or_nan::<f64, 2>(&[0.7, -0.2, 0.5], 0.3, rotation, &mut out);
        assert!(out.iter().all(|v| v.is_nan()), "{out:?}");
        let mut ok = [9.0; 2];
        rk4_step_or_nan::<f64, 2>(&[0.7, -0.2], 0.3, rotation, &mut ok);
        let mut by_array = [0.0; 2];
        rk4_step(&[0.7, -0.2], 0.3, rotation, &mut by_array);
        assert_eq!(ok, by_array);
    }

    #[test]
    fn euler_is_one_derivative_step() {
        let mut out = [0.0; 2];
        euler_step(&[0.7, -0.2], 0.3, rotation, &mut out);
        assert_eq!(out, [0.7 + 0.3 * -0.2, -0.2 - 0.3 * 0.7]);
    }
}
