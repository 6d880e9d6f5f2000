//! The landing function of MODEL.md §5 (paper eq. land_fcn): with the goal's height above the
//! deck `e = g^m_z − z_d` and the holding height `h_d`,
//!
//! ```text
//! h(e) = 1 / (1 + exp((e − h_d) / 0.15))     if e ≥ 0.16
//! h(e) = 1 / (1 + exp(−(e − h_d) / 0.01))    otherwise
//! ```
//!
//! With the default `h_d = 0.16` both branches meet at 0.5, so `h` is continuous; its
//! slope jumps at the switch from `+1/0.04` just below (where `h` falls to 0 as the goal
//! descends) to `−1/0.6` just above. Written once for every scalar, so the
//! tilt term `λ_u Σ h(e_g) μ` gets exact derivatives inside the multirotor's OCP.

use solver::Scalar;

/// Height above the deck at which the two branches switch, m.
pub const BRANCH_SWITCH_M: f64 = 0.16;

/// How far above the holding height `h_d` the multirotor holds while it approaches, m: the
/// coupling altitude of the approach is `z_d + h_d + 0.02` (MODEL.md §5.1), just above the
/// landing function's switch, where `h` is still small.
pub const HOLDING_MARGIN_M: f64 = 0.02;

/// The holding altitude above the deck centre, m (MODEL.md §6, step 1):
/// `max(h_d + 0.02, l_f + ½ s sin φ̄ + c_d)`, with the holding height `h_d`, the feet's
/// offset `l_f` below the reference point, the pad side `s`, the largest tilt `φ̄` the deck
/// may reach while the multirotor is over it, and the clearance `c_d`. A pad tilted by `φ̄`
/// rises `½ s sin φ̄` at its edge (in the pad frame the footprint reaches `½ s` from the
/// centre along the tilt axis), so the feet keep at least `c_d` above every point of the
/// deck the multirotor can be over. On a deck that stays within
/// `asin(2 (h_d + 0.02 − l_f − c_d) / s)` (11.5° by default) this is `h_d + 0.02`.
/// Tilts are clamped to `[0, π/2]`.
#[must_use]
pub fn holding_altitude_m(
    holding_height_m: f64,
    feet_offset_m: f64,
    deck_clearance_m: f64,
    pad_side_m: f64,
    max_tilt_rad: f64,
) -> f64 {
    let rise = 0.5 * pad_side_m * max_tilt_rad.clamp(0.0, std::f64::consts::FRAC_PI_2).sin();
    (holding_height_m + HOLDING_MARGIN_M).max(feet_offset_m + rise + deck_clearance_m)
}

/// `h(e)` for holding height `h_d` (m).
pub fn landing_function<T: Scalar>(e: T, holding_height_m: f64) -> T {
    let one = T::one();
    if e.re() >= BRANCH_SWITCH_M {
        one / (one + ((e - holding_height_m) / 0.15).exp())
    } else {
        one / (one + (-(e - holding_height_m) / 0.01).exp())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::Dual2_64;

    #[test]
    fn continuous_at_the_switch_with_the_default_holding_height() {
        let below = landing_function(BRANCH_SWITCH_M - 1e-12, 0.16);
        let above = landing_function(BRANCH_SWITCH_M, 0.16);
        assert!((below - 0.5).abs() < 1e-9 && (above - 0.5).abs() < 1e-15);
        // The authors' 0.3 m holding height makes h jump at the switch (MODEL.md §5).
        let jump = landing_function(0.16, 0.3) - landing_function(0.16 - 1e-9, 0.3);
        assert!(jump > 0.7, "{jump}");
    }

    #[test]
    fn vanishes_at_the_deck_and_far_above_with_the_closed_form_values() {
        // h(0) = 1/(1 + e^16), h(1) = 1/(1 + e^5.6), h(0.17) = 1/(1 + e^(1/15)).
        let cases: [(f64, f64); 3] = [
            (0.0, 1.125_351_6e-7),
            (1.0, 3.684_239_9e-3),
            (0.17, 0.483_339_5),
        ];
        for (e, expected) in cases {
            let h = landing_function(e, 0.16);
            assert!(
                (h - expected).abs() < 1e-6 * expected,
                "h({e}) = {h}, not {expected}"
            );
        }
    }

    #[test]
    fn the_slope_at_the_switch_is_plus_one_over_0_04_below_and_minus_one_over_0_6_above() {
        let step = 1e-7;
        let below = (landing_function(BRANCH_SWITCH_M - step, 0.16)
            - landing_function(BRANCH_SWITCH_M - 2.0 * step, 0.16))
            / step;
        let above = (landing_function(BRANCH_SWITCH_M + 2.0 * step, 0.16)
            - landing_function(BRANCH_SWITCH_M + step, 0.16))
            / step;
        assert!((below - 1.0 / 0.04).abs() < 1e-3, "{below}");
        assert!((above + 1.0 / 0.6).abs() < 1e-3, "{above}");
    }

    #[test]
    fn the_holding_altitude_rises_with_the_pad_edge_only_beyond_11_5_degrees() {
        // h_d 0.16, l_f 0.03, c_d 0.1, s 0.5: the edge term 0.13 + 0.25 sin φ̄ passes 0.18
        // at asin(0.2) = 11.54°.
        let hold = |deg: f64| holding_altitude_m(0.16, 0.03, 0.1, 0.5, deg.to_radians());
        assert!((hold(0.0) - 0.18).abs() < 1e-15 && (hold(11.5) - 0.18).abs() < 1e-15);
        let at_30: f64 = 0.13 + 0.25 * 0.5;
        assert!((hold(30.0) - at_30).abs() < 1e-12, "{}", hold(30.0));
        assert!(
            (hold(120.0) - 0.38).abs() < 1e-12,
            "clamped at 90°: {}",
            hold(120.0)
        );
    }

    #[test]
    fn dual_derivatives_match_the_formula() {
        for e in [0.05, 0.155, 0.2, 0.5] {
            let d = landing_function(Dual2_64::from_re(e).derivative(), 0.16);
            let scale = if e >= BRANCH_SWITCH_M { 0.15 } else { -0.01 };
            let h = landing_function(e, 0.16);
            // h = σ(−(e − h_d)/s) ⇒ h' = −h(1 − h)/s.
            let expected = -h * (1.0 - h) / scale;
            assert!(
                (d.v1 - expected).abs() < 1e-9 * (1.0 + expected.abs()),
                "{e}: {} vs {expected}",
                d.v1
            );
            assert!((d.re - h).abs() < 1e-15);
        }
    }
}
