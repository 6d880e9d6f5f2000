//! The multirotor with a roll/pitch/thrust commander (MODEL.md §2.1).
//!
//! State `x = [px, py, pz, vx, vy, vz, φ, θ]`, input `u = [φ_c, θ_c, T]` (T is the
//! mass-normalised collective thrust, m/s²), yaw held at zero:
//!
//! ```text
//! ṗ  = v
//! v̇x = T cosφ sinθ − dx vx
//! v̇y = −T sinφ     − dy vy
//! v̇z = T cosφ cosθ − g − dz vz
//! φ̇  = (kφ φ_c − φ) / τφ
//! θ̇  = (kθ θ_c − θ) / τθ
//! ```

use solver::Scalar;
use solver::discretize::rk4_step_or_nan;

use super::GRAVITY;

/// State dimension.
pub const NX: usize = 8;
/// Input dimension.
pub const NU: usize = 3;

/// Parameters of the multirotor model and its limits.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Multirotor {
    /// Gravity, m/s².
    pub gravity: f64,
    /// Roll response time constant τφ, s.
    pub tau_roll_secs: f64,
    /// Roll response gain kφ.
    pub gain_roll: f64,
    /// Pitch response time constant τθ, s.
    pub tau_pitch_secs: f64,
    /// Pitch response gain kθ.
    pub gain_pitch: f64,
    /// Linear drag coefficients (dx, dy, dz), 1/s.
    pub drag: [f64; 3],
    /// Bound on the commanded roll and pitch |φ_c|, |θ_c|, rad.
    pub max_tilt_cmd_rad: f64,
    /// Thrust range [T_min, T_max], m/s².
    pub thrust_range: [f64; 2],
    /// Bound on the roll and pitch angles |φ|, |θ|, rad.
    pub max_tilt_rad: f64,
    /// Bound on each velocity component, m/s.
    pub max_speed: f64,
}

impl Default for Multirotor {
    /// The identified Crazyflie 2.1 of MODEL.md §2.1.
    fn default() -> Self {
        Self {
            gravity: GRAVITY,
            tau_roll_secs: 0.25,
            gain_roll: 1.03,
            tau_pitch_secs: 0.17,
            gain_pitch: 1.035,
            drag: [0.0; 3],
            max_tilt_cmd_rad: 0.5,
            thrust_range: [2.0, 17.0],
            max_tilt_rad: 0.5,
            max_speed: 2.0,
        }
    }
}

impl Multirotor {
    /// The hover input `[0, 0, g]`.
    #[must_use]
    pub fn hover_input(&self) -> [f64; NU] {
        [0.0, 0.0, self.gravity]
    }

    /// Continuous dynamics `ẋ = f(x, u)`.
    pub fn xdot<T: Scalar>(&self, x: &[T], u: &[T], xdot: &mut [T]) {
        let (phi, theta) = (x[6], x[7]);
        let thrust = u[2];
        xdot[0] = x[3];
        xdot[1] = x[4];
        xdot[2] = x[5];
        xdot[3] = thrust * phi.cos() * theta.sin() - x[3] * self.drag[0];
        xdot[4] = -thrust * phi.sin() - x[4] * self.drag[1];
        xdot[5] = thrust * phi.cos() * theta.cos() - self.gravity - x[5] * self.drag[2];
        xdot[6] = (u[0] * self.gain_roll - phi) / self.tau_roll_secs;
        xdot[7] = (u[1] * self.gain_pitch - theta) / self.tau_pitch_secs;
    }

    /// One RK4 step of length `dt_secs` with the input held.
    pub fn step<T: Scalar>(&self, x: &[T], u: &[T], dt_secs: f64, x_next: &mut [T]) {
        rk4_step_or_nan::<T, NX>(x, dt_secs, |x, xd| self.xdot(x, u, xd), x_next);
    }

    /// [`Self::step`] in `f64` with its exact Jacobian by hand: writes `x_next` (the same
    /// operations as `step`, so the same value to the last bit) and `∂x_next/∂(x, u)` into
    /// `jac`, row `j` at `jac[j * stride..]` (`NX` state columns, then `NU` input columns;
    /// other columns are left untouched).
    ///
    /// The chain rule through the four RK4 stages `k_i = f(X_i, u)` keeps each row of
    /// `∂X/∂(x, u)` in the only shape it can take: a coefficient on its own column, for a
    /// position one on its velocity's column, and a dense part on the five columns
    /// `(φ, θ, φ_c, θ_c, T)` that drive the attitude and the thrust (`JacRow` below). That is
    /// about half the arithmetic of dense rows of width `NX + NU`.
    pub fn step_jacobian(
        &self,
        x: &[f64],
        u: &[f64],
        dt_secs: f64,
        x_next: &mut [f64],
        jac: &mut [f64],
        stride: usize,
    ) {
        let h = dt_secs;
        let half = 0.5 * dt_secs;
        let (thrust, d) = (u[2], self.drag);
        let (inv_tr, inv_tp) = (1.0 / self.tau_roll_secs, 1.0 / self.tau_pitch_secs);
        // dk = ∂f/∂x(X) · dX + ∂f/∂u.
        let deriv = |xs: &[f64; NX], dx: &[JacRow; NX], dk: &mut [JacRow; NX]| {
            let (sp, cp) = xs[6].sin_cos();
            let (st, ct) = xs[7].sin_cos();
            let a36 = -thrust * sp * st;
            let a37 = thrust * cp * ct;
            let a46 = -thrust * cp;
            let a56 = -thrust * sp * ct;
            let a57 = -thrust * cp * st;
            for i in 0..3 {
                // ṗ_i = v_i.
                dk[i] = JacRow {
                    own: 0.0,
                    vel: dx[i + 3].own,
                    att: dx[i + 3].att,
                };
            }
            let (b6, b7) = (&dx[6].att, &dx[7].att);
            let mut r3 = [0.0; NA];
            let mut r4 = [0.0; NA];
            let mut r5 = [0.0; NA];
            let mut r6 = [0.0; NA];
            let mut r7 = [0.0; NA];
            for c in 0..NA {
                r3[c] = a36 * b6[c] + a37 * b7[c] - d[0] * dx[3].att[c];
                r4[c] = a46 * b6[c] - d[1] * dx[4].att[c];
                r5[c] = a56 * b6[c] + a57 * b7[c] - d[2] * dx[5].att[c];
                r6[c] = -b6[c] * inv_tr;
                r7[c] = -b7[c] * inv_tp;
            }
            r3[4] += cp * st;
            r4[4] -= sp;
            r5[4] += cp * ct;
            r6[2] += self.gain_roll * inv_tr;
            r7[3] += self.gain_pitch * inv_tp;
            for (i, (att, drag)) in [(r3, d[0]), (r4, d[1]), (r5, d[2])].into_iter().enumerate() {
                dk[i + 3] = JacRow {
                    own: -drag * dx[i + 3].own,
                    vel: 0.0,
                    att,
                };
            }
            dk[6] = JacRow::attitude(r6);
            dk[7] = JacRow::attitude(r7);
        };
        let mut xs = [0.0; NX];
        xs.copy_from_slice(&x[..NX]);
        // dX_1 = [I 0].
        let mut dx = [JacRow::default(); NX];
        for row in &mut dx[..6] {
            row.own = 1.0;
        }
        dx[6].att[0] = 1.0;
        dx[7].att[1] = 1.0;
        let mut k = [0.0; NX];
        let mut dk = [JacRow::default(); NX];
        let mut acc = [0.0; NX];
        let mut dacc = [JacRow::default(); NX];
        // Stage weights and the step to the next stage point, as in `rk4_step`.
        for stage in 0..4 {
            self.xdot(&xs, u, &mut k);
            deriv(&xs, &dx, &mut dk);
            let next = if stage < 2 { half } else { h };
            for i in 0..NX {
                match stage {
                    0 => {
                        acc[i] = k[i];
                        dacc[i] = dk[i];
                    }
                    1 | 2 => {
                        acc[i] += k[i] * 2.0;
                        dacc[i].add_scaled(2.0, &dk[i]);
                    }
                    _ => {
                        acc[i] += k[i];
                        dacc[i].add_scaled(1.0, &dk[i]);
                    }
                }
                if stage < 3 {
                    xs[i] = x[i] + next * k[i];
                    dx[i] = dk[i].scaled(next);
                    if i < 6 {
                        dx[i].own += 1.0;
                    } else {
                        dx[i].att[i - 6] += 1.0;
                    }
                }
            }
        }
        for i in 0..NX {
            x_next[i] = x[i] + h * acc[i] / 6.0;
            let row = &mut jac[i * stride..i * stride + NX + NU];
            row[..6].fill(0.0);
            let r = &dacc[i];
            for (out, v) in row[6..].iter_mut().zip(r.att) {
                *out = h * v / 6.0;
            }
            if i < 6 {
                row[i] = h * r.own / 6.0 + 1.0;
            } else {
                row[i] += 1.0;
            }
            if i < 3 {
                row[i + 3] = h * r.vel / 6.0;
            }
        }
    }

    /// Adds `Σ_j λ_j ∇²x_next_j` of [`Self::step`] to `hess` (row-major, row `a` at
    /// `hess[a * stride..]`, over `z = (x, u, …)`).
    ///
    /// Only the five variables `(φ, θ, φ_c, θ_c, T)` enter the step nonlinearly: the
    /// attitude follows its command linearly, the thrust acts through `T cosφ sinθ`,
    /// `T sinφ`, `T cosφ cosθ`, and positions and velocities enter every RK4 stage
    /// affinely with constant coefficients. So the Hessian of every component is zero
    /// outside that 5 × 5 block, which one pass of second-order dual numbers over five
    /// directions gives exactly (instead of fourteen: `Dual2SVec64<5>` carries 31 numbers,
    /// `Dual2SVec64<14>` 211).
    pub fn step_hessian(
        &self,
        x: &[f64],
        u: &[f64],
        dt_secs: f64,
        lambda: &[f64],
        hess: &mut [f64],
        stride: usize,
    ) {
        type D = num_dual::Dual2SVec64<5>;
        /// The nonlinear variables' indices in `z = (x, u)`.
        const NONLINEAR: [usize; 5] = [6, 7, NX, NX + 1, NX + 2];
        let mut xd = [D::from_re(0.0); NX];
        let mut ud = [D::from_re(0.0); NU];
        for i in 0..NX {
            xd[i] = D::from_re(x[i]);
        }
        for i in 0..NU {
            ud[i] = D::from_re(u[i]);
        }
        for (dir, &v) in NONLINEAR.iter().enumerate() {
            if v < NX {
                xd[v] = xd[v].derivative(dir);
            } else {
                ud[v - NX] = ud[v - NX].derivative(dir);
            }
        }
        let mut xn = [D::from_re(0.0); NX];
        self.step(&xd, &ud, dt_secs, &mut xn);
        let mut lag = D::from_re(0.0);
        for j in 0..NX {
            lag += xn[j] * lambda[j];
        }
        if let Some(h) = lag.v2.0.as_ref() {
            for (a, &ra) in NONLINEAR.iter().enumerate() {
                for (b, &cb) in NONLINEAR.iter().enumerate() {
                    hess[ra * stride + cb] += h[(a, b)];
                }
            }
        }
    }

    /// Lower and upper state bounds (positions unbounded).
    #[must_use]
    pub fn state_bounds(&self) -> ([f64; NX], [f64; NX]) {
        let inf = f64::INFINITY;
        let (v, a) = (self.max_speed, self.max_tilt_rad);
        (
            [-inf, -inf, -inf, -v, -v, -v, -a, -a],
            [inf, inf, inf, v, v, v, a, a],
        )
    }

    /// Lower and upper input bounds.
    #[must_use]
    pub fn input_bounds(&self) -> ([f64; NU], [f64; NU]) {
        let c = self.max_tilt_cmd_rad;
        ([-c, -c, self.thrust_range[0]], [c, c, self.thrust_range[1]])
    }
}

/// Columns of `(x, u)` that drive the attitude and thrust: `(φ, θ, φ_c, θ_c, T)`, i.e.
/// state columns 6, 7 and the three input columns.
const NA: usize = 3 + NU - 1;

/// One row of `∂X/∂(x, u)` inside [`Multirotor::step_jacobian`]: `own` on the row's
/// own column (rows 0-5), `vel` on its velocity's column (position rows 0-2), and `att`
/// on the [`NA`] attitude and input columns; every other entry is structurally zero.
#[derive(Debug, Clone, Copy, Default)]
struct JacRow {
    own: f64,
    vel: f64,
    att: [f64; NA],
}

impl JacRow {
    fn attitude(att: [f64; NA]) -> Self {
        Self {
            own: 0.0,
            vel: 0.0,
            att,
        }
    }

    fn scaled(&self, a: f64) -> Self {
        Self {
            own: a * self.own,
            vel: a * self.vel,
            att: self.att.map(|v| a * v),
        }
    }

    fn add_scaled(&mut self, a: f64, o: &Self) {
        self.own += o.own * a;
        self.vel += o.vel * a;
        for (v, w) in self.att.iter_mut().zip(o.att) {
            *v += w * a;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 5 × 5 block of [`Multirotor::step_hessian`] is the whole Hessian: full
    /// second-order duals over all eleven variables give the same numbers there and zero
    /// everywhere else.
    #[test]
    fn step_hessian_matches_full_second_order_duals() {
        use num_dual::Dual2SVec64;
        type D = Dual2SVec64<{ NX + NU }>;
        let m = Multirotor {
            drag: [0.1, 0.2, 0.3],
            ..Multirotor::default()
        };
        let x = [0.3, -0.2, 1.3, 0.5, -0.4, 0.2, 0.3, -0.25];
        let u = [0.2, -0.4, 11.0];
        let lambda = [0.7, -1.1, 0.4, 2.0, -0.6, 1.3, -0.9, 0.5];
        for dt in [0.02, 0.1] {
            let stride = NX + NU + 3;
            let mut hess = vec![0.25; (NX + NU + 3) * stride];
            m.step_hessian(&x, &u, dt, &lambda, &mut hess, stride);
            let xd: Vec<D> = (0..NX).map(|i| D::from_re(x[i]).derivative(i)).collect();
            let ud: Vec<D> = (0..NU)
                .map(|i| D::from_re(u[i]).derivative(NX + i))
                .collect();
            let mut xn = [D::from_re(0.0); NX];
            m.step(&xd, &ud, dt, &mut xn);
            let mut lag = D::from_re(0.0);
            for j in 0..NX {
                lag += xn[j] * lambda[j];
            }
            let h = lag.v2.0.as_ref().unwrap();
            let mut nonzero = 0;
            for a in 0..NX + NU {
                for b in 0..NX + NU {
                    let got = hess[a * stride + b] - 0.25;
                    let want = h[(a, b)];
                    assert!(
                        (got - want).abs() <= 1e-12 * (1.0 + want.abs()),
                        "∂²/∂z[{a}]∂z[{b}]: {got} vs {want}"
                    );
                    nonzero += usize::from(want != 0.0);
                }
            }
            assert!(nonzero >= 15, "{nonzero}");
            // Columns past the state and input are untouched.
            assert!(
                (0..NX + NU).all(|a| hess[a * stride + NX + NU].to_bits() == 0.25_f64.to_bits())
            );
        }
    }

    #[test]
    fn step_jacobian_matches_dual_numbers() {
        use num_dual::DualSVec64;
        type D = DualSVec64<{ NX + NU }>;
        let m = Multirotor {
            drag: [0.1, 0.2, 0.3],
            ..Multirotor::default()
        };
        let points: [([f64; NX], [f64; NU]); 3] = [
            (
                [0.3, -0.2, 1.3, 0.5, -0.4, 0.2, 0.3, -0.25],
                [0.2, -0.4, 11.0],
            ),
            ([0.0; NX], m.hover_input()),
            (
                [-1.0, 2.0, 0.5, -1.9, 1.7, -0.3, -0.5, 0.5],
                [-0.5, 0.5, 2.0],
            ),
        ];
        for (x, u) in points {
            for dt in [0.02, 0.1] {
                let stride = NX + NU + 3;
                let mut jac = vec![f64::NAN; NX * stride];
                let mut xn = [0.0; NX];
                m.step_jacobian(&x, &u, dt, &mut xn, &mut jac, stride);
                let mut xn_ref = [0.0; NX];
                m.step(&x, &u, dt, &mut xn_ref);
                // Bit for bit.
                assert_eq!(xn.map(f64::to_bits), xn_ref.map(f64::to_bits), "value");
                let xd: Vec<D> = (0..NX).map(|i| D::from_re(x[i]).derivative(i)).collect();
                let ud: Vec<D> = (0..NU)
                    .map(|i| D::from_re(u[i]).derivative(NX + i))
                    .collect();
                let mut xnd = [D::from_re(0.0); NX];
                m.step(&xd, &ud, dt, &mut xnd);
                for i in 0..NX {
                    assert_eq!(xnd[i].re.to_bits(), xn[i].to_bits());
                    let e = xnd[i].eps.0.as_ref().unwrap();
                    for c in 0..NX + NU {
                        let (a, b) = (jac[i * stride + c], e[c]);
                        assert!(
                            (a - b).abs() <= 1e-13 * (1.0 + b.abs()),
                            "∂x⁺[{i}]/∂z[{c}]: {a} vs {b}"
                        );
                    }
                    // Columns past the state and input are not written.
                    assert!(
                        jac[i * stride + NX + NU..(i + 1) * stride]
                            .iter()
                            .all(|v| v.is_nan())
                    );
                }
            }
        }
    }

    #[test]
    fn hover_is_an_equilibrium() {
        let m = Multirotor::default();
        let x = [0.3, -0.2, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut xd = [1.0; NX];
        m.xdot(&x, &m.hover_input(), &mut xd);
        assert!(xd.iter().all(|v| v.abs() < 1e-15), "{xd:?}");
    }

    #[test]
    fn attitude_is_first_order_with_gain() {
        // θ̇ = (kθ θ_c − θ)/τθ from θ = 0: after one τ, θ = kθ θ_c (1 − e⁻¹).
        let m = Multirotor::default();
        let mut x = [0.0; NX];
        let u = [0.0, 0.2, m.gravity];
        let dt = 1e-3;
        let steps = (m.tau_pitch_secs / dt).round() as usize;
        for _ in 0..steps {
            let mut xn = [0.0; NX];
            m.step(&x, &u, dt, &mut xn);
            x = xn;
        }
        let expected = m.gain_pitch * 0.2 * (1.0 - (-1.0_f64).exp());
        assert!((x[7] - expected).abs() < 1e-9, "{} vs {expected}", x[7]);
        // Positive pitch accelerates forward (+x).
        assert!(x[3] > 0.0);
    }
}
