//! What the multirotor measures of the deck's motion at sea: its heave `h` (m) and tilt
//! `φ_m` (rad), and from their recent history
//!
//! ```text
//! ḣ   = (h_now − h_first) / (t_now − t_first)      over the last HEAVE_RATE_WINDOW_SECS
//! φ̇_m = (φ_now − φ_first) / (t_now − t_first)      over the same window
//! ĥ   = max h                                        over the last HEAVE_CREST_WINDOW_SECS
//! ```
//!
//! The deck's height for the multirotor's OCP is `z_d = z_d0 + h`; the approach holds above
//! the crest, `z_d0 + ĥ + h_hold`; the touchdown guard carries the deck on at `max(0, ḣ)`
//! and the measured tilt at `max(0, φ̇_m)` to the predicted contact. Off the sea nothing is
//! measured: `h = 0`, `ḣ = 0`, `ĥ = 0` and no tilt.

use std::collections::VecDeque;

/// The window over which the touchdown guard takes the deck's heave rate from its
/// measured heave, s: five 50 Hz periods, so 5 mm of noise on the heave is 0.07 m/s on the
/// rate.
pub const HEAVE_RATE_WINDOW_SECS: f64 = 0.1;

/// The window over which the approach takes the deck's crest from its measured heave, s:
/// longer than the sea's wave periods (about 2 s at `H_s` 0.4 m), so a vehicle holding
/// above the crest is not caught by the deck rising under it.
pub const HEAVE_CREST_WINDOW_SECS: f64 = 3.0;

/// The deck's measured heave and tilt and their recent history.
#[derive(Debug, Clone, Default)]
pub(super) struct DeckMotion {
    /// The deck's measured heave `h`, m ([`DeckMotion::set_heave`]).
    pub(super) heave_m: f64,
    /// The deck's measured tilt `φ_m`, rad ([`DeckMotion::set_tilt`]; `None` off the sea,
    /// where the vehicle does not measure the deck).
    tilt_rad: Option<f64>,
    /// The measured heave of the last [`HEAVE_CREST_WINDOW_SECS`], `(t, h)`.
    crest_history: VecDeque<(f64, f64)>,
    /// The measured heave and tilt of the last [`HEAVE_RATE_WINDOW_SECS`], `(t, h, φ_m)`
    /// (the tilt NaN while not measured).
    heave_history: VecDeque<(f64, f64, f64)>,
}

impl DeckMotion {
    /// Sets the measured heave `h` to `heave_m` clamped to ±2 m; a non-finite value is
    /// ignored.
    pub(super) fn set_heave(&mut self, heave_m: f64) {
        if heave_m.is_finite() {
            self.heave_m = heave_m.clamp(-2.0, 2.0);
        }
    }

    /// Sets the measured tilt `φ_m` to `tilt_rad` clamped to `[0, π/2]`; a non-finite value
    /// is ignored.
    pub(super) fn set_tilt(&mut self, tilt_rad: f64) {
        if tilt_rad.is_finite() {
            self.tilt_rad = Some(tilt_rad.clamp(0.0, std::f64::consts::FRAC_PI_2));
        }
    }

    /// The measured tilt `φ_m` and its rate `φ̇_m` over the last
    /// [`HEAVE_RATE_WINDOW_SECS`], `(φ_now − φ_first)/(t_now − t_first)`, rad and rad/s
    /// (`None` while the tilt is not measured; a rate of 0 before two measurements, or
    /// when it is not finite).
    pub(super) fn measured_tilt(&self) -> Option<(f64, f64)> {
        let tilt = self.tilt_rad?;
        let rate = match (self.heave_history.front(), self.heave_history.back()) {
            (Some(&(t0, _, a0)), Some(&(t1, _, a1))) if t1 > t0 && a0.is_finite() => {
                (a1 - a0) / (t1 - t0)
            }
            _ => 0.0,
        };
        Some((tilt, if rate.is_finite() { rate } else { 0.0 }))
    }

    /// The heave rate `ḣ`, m/s: the slope over the last [`HEAVE_RATE_WINDOW_SECS`],
    /// `(h_now − h_first)/(t_now − t_first)` (0 before two measurements, and off the sea,
    /// where the heave is not tracked and stays 0).
    pub(super) fn heave_rate_m_s(&self) -> f64 {
        match (self.heave_history.front(), self.heave_history.back()) {
            (Some(&(t0, h0, _)), Some(&(t1, h1, _))) if t1 > t0 => (h1 - h0) / (t1 - t0),
            _ => 0.0,
        }
    }

    /// The crest `ĥ`, m: the highest heave of the last [`HEAVE_CREST_WINDOW_SECS`] and the
    /// heave now (0 off the sea). The approach holds its altitude above the crest, not above
    /// the heave now: a vehicle following the deck down into a trough cannot climb as fast
    /// as the deck rises after it.
    pub(super) fn crest_m(&self) -> f64 {
        self.crest_history
            .iter()
            .map(|&(_, h)| h)
            .fold(self.heave_m, f64::max)
    }

    /// Notes the heave and tilt at `now_secs` into both windows, dropping what is older
    /// than each window (a non-finite time is ignored).
    pub(super) fn note(&mut self, now_secs: f64) {
        if !now_secs.is_finite() {
            return;
        }
        self.crest_history.push_back((now_secs, self.heave_m));
        while self
            .crest_history
            .front()
            .is_some_and(|&(t, _)| now_secs - t > HEAVE_CREST_WINDOW_SECS + 1e-9)
        {
            self.crest_history.pop_front();
        }
        let tilt = self.tilt_rad.unwrap_or(f64::NAN);
        self.heave_history.push_back((now_secs, self.heave_m, tilt));
        while self
            .heave_history
            .front()
            .is_some_and(|&(t, _, _)| now_secs - t > HEAVE_RATE_WINDOW_SECS + 1e-9)
        {
            self.heave_history.pop_front();
        }
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact values by construction (clamps, zeros)
mod tests {
    use super::*;

    #[test]
    fn the_rate_is_the_window_s_slope_and_the_crest_its_highest_heave() {
        let mut d = DeckMotion::default();
        assert_eq!(
            (d.heave_rate_m_s(), d.crest_m(), d.measured_tilt()),
            (0.0, 0.0, None)
        );
        // h = 0.3 sin(π t), φ_m = 0.1 + 0.2 t, sampled every 20 ms for 4 s.
        let (h, phi) = (
            |t: f64| 0.3 * (std::f64::consts::PI * t).sin(),
            |t: f64| 0.1 + 0.2 * t,
        );
        let mut crest: f64 = f64::NEG_INFINITY;
        for k in 0..=200 {
            let t = 0.02 * f64::from(k);
            d.set_heave(h(t));
            d.set_tilt(phi(t));
            d.note(t);
            if t >= 1.0 - 1e-9 {
                crest = crest.max(h(t));
            }
        }
        // The rate window holds 3.90..4.00 s: five steps back from t = 4.
        let (t0, t1) = (0.02 * 195.0, 4.0);
        let rate = (h(t1) - h(t0)) / (t1 - t0);
        assert!(
            (d.heave_rate_m_s() - rate).abs() < 1e-12,
            "{}",
            d.heave_rate_m_s()
        );
        let (tilt, tilt_rate) = d.measured_tilt().unwrap();
        assert!((tilt - phi(t1)).abs() < 1e-15);
        assert!((tilt_rate - 0.2).abs() < 1e-9, "{tilt_rate}");
        // The crest window holds 1.00..4.00 s, whose highest sample is the crest at 2.5 s.
        assert!((d.crest_m() - 0.3).abs() < 1e-12 && (d.crest_m() - crest).abs() < 1e-15);
        // Out-of-range and non-finite measurements.
        d.set_heave(5.0);
        d.set_tilt(f64::NAN);
        assert_eq!(d.heave_m, 2.0);
        assert_eq!(d.measured_tilt().map(|m| m.0), Some(phi(t1)));
        d.set_heave(f64::INFINITY);
        assert_eq!(d.heave_m, 2.0);
    }
}
