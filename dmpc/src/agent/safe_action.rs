//! The multirotor's safe action (MODEL.md §6, step 6): the agent's fallback when no plan
//! is left, and the hardware's abort and take-off paths. A PD law with fixed gains, each
//! output clamped to the model's input limits (MODEL.md §2.1):
//!
//! ```text
//! T   = clamp(g + a_z,ref + 4 (z_ref − z) + 3 (v_z,ref − v_z),  T_min, T_max)
//! θ_c = clamp( 0.3 (x_ref − x) − 0.3 v_x,  ±θ_max)
//! φ_c = clamp(−0.3 (y_ref − y) + 0.3 v_y,  ±θ_max)
//! ```
//!
//! (the horizontal errors 0 without a horizontal reference: the attitude levels and the
//! horizontal velocity is damped).

use crate::models::multirotor::{NU as MR_NU, NX as MR_NX};

/// The safe action's control law (the agent's fallback, and the hardware abort and
/// take-off paths): level the attitude, damp the horizontal velocity, and track the
/// altitude `z_ref` (m) with the vertical speed `vz_ref` (m/s) by a PD law on the thrust,
/// `T = g + 4 (z_ref − z) + 3 (vz_ref − v_z)`, `θ_c = −0.3 v_x`, `φ_c = 0.3 v_y`, each
/// clamped to the model's input limits (MODEL.md §2.1).
#[must_use]
pub fn safe_altitude_input(
    model: &crate::models::Multirotor,
    x: &[f64; MR_NX],
    z_ref: f64,
    vz_ref: f64,
) -> [f64; MR_NU] {
    safe_hold_input(model, x, None, [z_ref, vz_ref, 0.0])
}

/// [`safe_altitude_input`] with a vertical reference `[z_ref, vz_ref, az_ref]` (m, m/s,
/// m/s²; the acceleration is fed forward: `T = g + az_ref + 4 (z_ref − z) + 3 (vz_ref −
/// v_z)`), that also holds a horizontal position `xy_ref` (m) when given:
/// `θ_c = 0.3 (x_ref − x) − 0.3 v_x`, `φ_c = −0.3 (y_ref − y) + 0.3 v_y` (with
/// `v̇x ≈ g θ`, `v̇y ≈ −g φ` about hover this is `ë = −2.94 e − 2.94 ė` per axis:
/// ω_n = 1.7 rad/s, ζ = 0.86, slower than the attitude response), then clamped.
#[must_use]
pub fn safe_hold_input(
    model: &crate::models::Multirotor,
    x: &[f64; MR_NX],
    xy_ref: Option<[f64; 2]>,
    vertical: [f64; 3],
) -> [f64; MR_NU] {
    let [z_ref, vz_ref, az_ref] = vertical;
    let t = (model.gravity + az_ref + 4.0 * (z_ref - x[2]) + 3.0 * (vz_ref - x[5]))
        .clamp(model.thrust_range[0], model.thrust_range[1]);
    let c = model.max_tilt_cmd_rad;
    let (ex, ey) = xy_ref.map_or((0.0, 0.0), |r| (r[0] - x[0], r[1] - x[1]));
    [
        (-0.3 * ey + 0.3 * x[4]).clamp(-c, c),
        (0.3 * ex - 0.3 * x[3]).clamp(-c, c),
        t,
    ]
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact values by construction (clamps, zeros)
mod tests {
    use super::*;
    use crate::models::Multirotor;

    #[test]
    fn the_pd_law_gives_the_hand_computed_inputs_and_clamps_them() {
        let model = Multirotor::default();
        let g = model.gravity;
        // At (0.1, −0.2, 0.9) moving (0.05, −0.04, 0.1) m/s toward (0.3, 0.1) at 1 m,
        // feeding forward 0.5 m/s²:
        // T = g + 0.5 + 4 · 0.1 + 3 · (0 − 0.1) = g + 0.6,
        // θ_c = 0.3 · 0.2 − 0.3 · 0.05 = 0.045, φ_c = −0.3 · 0.3 + 0.3 · (−0.04) = −0.102.
        let x = [0.1, -0.2, 0.9, 0.05, -0.04, 0.1, 0.0, 0.0];
        let u = safe_hold_input(&model, &x, Some([0.3, 0.1]), [1.0, 0.0, 0.5]);
        assert!((u[0] + 0.102).abs() < 1e-15, "{u:?}");
        assert!((u[1] - 0.045).abs() < 1e-15, "{u:?}");
        assert!((u[2] - (g + 0.6)).abs() < 1e-12, "{u:?}");
        // Without a horizontal reference: level, the velocity damped;
        // T = g + 4 · 0.1 + 3 · (0.2 − 0.1) = g + 0.7.
        let u = safe_altitude_input(&model, &x, 1.0, 0.2);
        assert!(
            (u[0] + 0.012).abs() < 1e-15 && (u[1] + 0.015).abs() < 1e-15,
            "{u:?}"
        );
        assert!((u[2] - (g + 0.7)).abs() < 1e-12, "{u:?}");
        // Far from the references every output sits at its limit.
        let c = model.max_tilt_cmd_rad;
        let up = safe_hold_input(&model, &x, Some([100.0, -100.0]), [100.0, 0.0, 0.0]);
        assert_eq!(up, [c, c, model.thrust_range[1]]);
        let down = safe_hold_input(&model, &x, Some([-100.0, 100.0]), [-100.0, 0.0, 0.0]);
        assert_eq!(down, [-c, -c, model.thrust_range[0]]);
    }
}
