//! The vessel's response to a sea: heave, roll and pitch of a small
//! vessel from closed-form response amplitude operators (RAOs), and the deck's motion at
//! the pad, with its lever arm from the centre of flotation.
//!
//! Each mode `j` (heave 3, roll 4, pitch 5) is a linear single-degree-of-freedom oscillator
//! at its natural frequency `ω_j` with damping ratio `ζ_j`, driven by the long-wave
//! (Froude-Krylov) excitation of a box-shaped hull of length `L`, beam `B` and draft `T`,
//! averaged over the hull as in Jensen, Mansour & Olsen (2004), *Estimation of ship motions
//! using closed-form expressions*, Ocean Engineering 31, 61-85. For a component of
//! amplitude `a`, wave number `k`, travelling at `β` relative to the bow (`k_x = k cos β`,
//! `k_y = k sin β` in the body frame, x forward, y left), with phase `χ` at the centre of
//! flotation and `s(u) = sin u / u`, `g(u) = 3(sin u − u cos u)/u³` (both → 1 as u → 0):
//!
//! ```text
//! heave z_s = a e^{−kT} s(k_x L/2) s(k_y B/2) cos χ            (the averaged elevation)
//! pitch α_s = −a k_x e^{−kT} g(k_x L/2) s(k_y B/2) sin χ       (minus the averaged slope)
//! roll  β_s =  a k_y e^{−kT} g(k_y B/2) s(k_x L/2) sin χ       (the averaged slope)
//! H_j(ω_e)  = 1 / (1 − r² + 2iζ_j r),   r = ω_e/ω_j,   ω_e = ω − k·v   (encounter)
//! ```
//!
//! and the response is `Re(H_j · static_j)` in complex form: at low frequency the hull
//! follows the surface (heave → elevation, tilt → slope); at resonance `|H_j| = 1/(2ζ_j)`.
//! `α` is the pitch about +y (positive: bow down), `β` the roll about +x (positive: port,
//! +y, up), as the pad's attitude (MODEL.md §2.3). The deck's height at the body point
//! `(x_b, y_b)` is `z − x_b α + y_b β` (small angles).
//!
//! The defaults are Fossen's Otter USV (Maritime Robotics; L = 2.0 m, B = 1.08 m, 55 kg
//! hull with a 25 kg payload) as modelled in Fossen's Python Vehicle Simulator,
//! `src/python_vehicle_simulator/vehicles/otter.py`: its draft, its natural frequencies
//! `w3`, `w4`, `w5` from its mass and restoring matrices, its relative dampings (0.3, 0.2,
//! 0.4) and its centre of flotation (LCF = −0.2 m). See `docs/DECISIONS.md`.

use serde::{Deserialize, Serialize};

use super::SeaError;
use super::spectrum::Component;

/// A vessel's seakeeping parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Vessel {
    /// Length `L`, m.
    pub length_m: f64,
    /// Beam `B`, m (for a catamaran, the overall beam).
    pub beam_m: f64,
    /// Draft `T`, m.
    pub draft_m: f64,
    /// Transverse metacentric height `GM_T`, m (informational: the roll period is given).
    pub metacentric_height_m: f64,
    /// Natural periods `[T_3, T_4, T_5]` of heave, roll and pitch, s.
    pub natural_periods_secs: [f64; 3],
    /// Damping ratios `[ζ_3, ζ_4, ζ_5]`.
    pub damping_ratios: [f64; 3],
    /// The pad's position on the deck from the centre of flotation `[x_b, y_b]`, m.
    pub pad_from_flotation_m: [f64; 2],
}

impl Default for Vessel {
    /// The Otter USV of `otter.py` (see the module's doc): draft 0.195 m, `GM_T` = 1.23 m,
    /// natural periods 0.84 s (heave), 1.01 s (roll), 0.86 s (pitch), relative dampings
    /// 0.3, 0.2, 0.4; the pad at the centre of flotation.
    fn default() -> Self {
        Self {
            length_m: 2.0,
            beam_m: 1.08,
            draft_m: 0.195,
            metacentric_height_m: 1.23,
            natural_periods_secs: [0.841, 1.008, 0.858],
            damping_ratios: [0.3, 0.2, 0.4],
            pad_from_flotation_m: [0.0, 0.0],
        }
    }
}

/// Heave, roll and pitch, and their rates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct DeckMotion {
    /// Heave of the deck at the pad, m (up).
    pub heave_m: f64,
    /// Roll `β` (about x), rad.
    pub roll_rad: f64,
    /// Pitch `α` (about y), rad.
    pub pitch_rad: f64,
    /// `d heave/dt` at the pad, m/s.
    pub heave_rate_m_s: f64,
    /// `dβ/dt`, rad/s.
    pub roll_rate_rad_s: f64,
    /// `dα/dt`, rad/s.
    pub pitch_rate_rad_s: f64,
}

impl DeckMotion {
    /// The pad's attitude `[α, β]` (MODEL.md §2.3's order).
    #[must_use]
    pub fn attitude(&self) -> [f64; 2] {
        [self.pitch_rad, self.roll_rad]
    }
}

/// Where the vessel is and how it moves (world frame): position of its centre of flotation,
/// heading and velocity over ground.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct VesselPose {
    /// `[x, y]`, m.
    pub position_m: [f64; 2],
    /// Heading `ψ`, rad.
    pub heading_rad: f64,
    /// Velocity `[v_x, v_y]`, m/s.
    pub velocity_m_s: [f64; 2],
}

impl VesselPose {
    /// The vessel at rest at the carrier pose `[x, y, ψ]` (a trial's `platform.start`).
    #[must_use]
    pub fn at_rest([x, y, heading_rad]: [f64; 3]) -> Self {
        Self {
            position_m: [x, y],
            heading_rad,
            velocity_m_s: [0.0; 2],
        }
    }
}

/// `sin u / u`.
fn sinc(u: f64) -> f64 {
    if u.abs() < 1e-4 {
        1.0 - u * u / 6.0
    } else {
        u.sin() / u
    }
}

/// `3(sin u − u cos u)/u³`, the moment-averaging factor (→ 1 − u²/10 as u → 0).
fn moment_factor(u: f64) -> f64 {
    if u.abs() < 1e-2 {
        1.0 - u * u / 10.0
    } else {
        3.0 * (u.sin() - u * u.cos()) / u.powi(3)
    }
}

/// A complex number `(re, im)`.
pub type C = (f64, f64);

fn cmul(a: C, b: C) -> C {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}

impl Vessel {
    /// Checks every field, naming the first bad one.
    ///
    /// # Errors
    /// [`SeaError::Invalid`] naming the field.
    pub fn validate(&self) -> Result<(), SeaError> {
        let positive = [
            ("length_m", self.length_m),
            ("beam_m", self.beam_m),
            ("draft_m", self.draft_m),
            ("metacentric_height_m", self.metacentric_height_m),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0 && v <= 500.0) {
                return Err(SeaError::Invalid(format!(
                    "sea.vessel.{field}: must be in (0, 500], got {v}"
                )));
            }
        }
        for (i, &t) in self.natural_periods_secs.iter().enumerate() {
            if !(t.is_finite() && (0.05..=60.0).contains(&t)) {
                return Err(SeaError::Invalid(format!(
                    "sea.vessel.natural_periods_secs[{i}]: must be in [0.05, 60] s, got {t}"
                )));
            }
        }
        for (i, &z) in self.damping_ratios.iter().enumerate() {
            if !(z.is_finite() && (0.005..=2.0).contains(&z)) {
                return Err(SeaError::Invalid(format!(
                    "sea.vessel.damping_ratios[{i}]: must be in [0.005, 2], got {z}"
                )));
            }
        }
        let [x, y] = self.pad_from_flotation_m;
        if !(x.is_finite() && y.is_finite() && x.abs() <= self.length_m && y.abs() <= self.beam_m) {
            return Err(SeaError::Invalid(
                "sea.vessel.pad_from_flotation_m: must be finite and on the deck (|x| ≤ L, |y| ≤ B)"
                    .into(),
            ));
        }
        Ok(())
    }

    /// The oscillator `H_j(ω_e) = 1/(1 − r² + 2iζ r)` of mode `j` (0 heave, 1 roll,
    /// 2 pitch), `r = ω_e/ω_j`.
    #[must_use]
    pub fn amplification(&self, mode: usize, omega_e: f64) -> (f64, f64) {
        let wn = 2.0 * std::f64::consts::PI / self.natural_periods_secs[mode];
        let r = omega_e / wn;
        let (re, im) = (1.0 - r * r, 2.0 * self.damping_ratios[mode] * r);
        let d = re * re + im * im;
        (re / d, -im / d)
    }

    /// The complex static responses `[heave, roll, pitch]` per unit wave amplitude of a
    /// component of wave number `k` at `β` off the bow, as multiples of `e^{iχ}`
    /// (`cos χ ↔ 1`, `sin χ ↔ −i`).
    #[must_use]
    pub fn static_response(&self, k: f64, beta_rad: f64) -> [C; 3] {
        let (kx, ky) = (k * beta_rad.cos(), k * beta_rad.sin());
        let depth = (-k * self.draft_m).exp();
        let (ul, ub) = (0.5 * kx * self.length_m, 0.5 * ky * self.beam_m);
        let heave = depth * sinc(ul) * sinc(ub);
        let pitch = -kx * depth * moment_factor(ul) * sinc(ub);
        let roll = ky * depth * moment_factor(ub) * sinc(ul);
        // sin χ = Re(−i e^{iχ}).
        [(heave, 0.0), (0.0, -roll), (0.0, -pitch)]
    }

    /// The heave at the pad from the hull's `[heave, roll, pitch]` at the centre of
    /// flotation (or their rates, or one part of their RAOs): `z − x_b θ + y_b φ` for the
    /// pad at `(x_b, y_b)`, small angles.
    #[must_use]
    pub fn heave_at_pad(&self, [heave, roll, pitch]: [f64; 3]) -> f64 {
        let [xb, yb] = self.pad_from_flotation_m;
        heave - xb * pitch + yb * roll
    }

    /// The pad's heave RAO from the hull's ([`Self::heave_at_pad`] of each part).
    #[must_use]
    pub fn pad_heave_rao(&self, h: &[C; 3]) -> C {
        (
            self.heave_at_pad([h[0].0, h[1].0, h[2].0]),
            self.heave_at_pad([h[0].1, h[1].1, h[2].1]),
        )
    }

    /// The RAOs `[heave (m/m), roll (rad/m), pitch (rad/m)]` as complex multiples of
    /// `a e^{iχ}` at the centre of flotation, at encounter frequency `ω_e`.
    #[must_use]
    pub fn rao(&self, k: f64, beta_rad: f64, omega_e: f64) -> [C; 3] {
        let s = self.static_response(k, beta_rad);
        [0, 1, 2].map(|j| cmul(s[j], self.amplification(j, omega_e)))
    }

    /// The encounter frequency `ω_e = ω − k·v` of component `c` seen from a vessel at
    /// `pose`, and its RAOs there ([`Vessel::rao`], `β` the wave's direction off the bow).
    #[must_use]
    pub fn encounter(&self, c: &Component, pose: &VesselPose) -> (f64, [C; 3]) {
        let (sd, cd) = c.direction_rad.sin_cos();
        let [vx, vy] = pose.velocity_m_s;
        let omega_e = c.omega_rad_s - c.wavenumber_rad_m * (vx * cd + vy * sd);
        let beta = c.direction_rad - pose.heading_rad;
        (omega_e, self.rao(c.wavenumber_rad_m, beta, omega_e))
    }

    /// The deck's motion at the pad at time `t_secs` for the sea `components` and the
    /// vessel's `pose` (quasi-steady: the RAOs at the current heading and encounter
    /// frequencies).
    #[must_use]
    pub fn deck_motion(
        &self,
        components: &[Component],
        pose: &VesselPose,
        t_secs: f64,
    ) -> DeckMotion {
        let encounters = components.iter().map(|c| self.encounter(c, pose));
        self.deck_motion_from(components, encounters, pose.position_m, t_secs)
    }

    /// [`Self::deck_motion`] with each component's encounter frequency and RAOs given
    /// (`encounters`, in the components' order, as [`Self::encounter`] gives them), the
    /// vessel at `position_m`.
    pub fn deck_motion_from(
        &self,
        components: &[Component],
        encounters: impl IntoIterator<Item = (f64, [C; 3])>,
        position_m: [f64; 2],
        t_secs: f64,
    ) -> DeckMotion {
        let [px, py] = position_m;
        let mut out = [0.0_f64; 3];
        let mut rate = [0.0_f64; 3];
        for (c, (omega_e, rao)) in components.iter().zip(encounters) {
            let chi = c.phase_at(t_secs, px, py);
            let e = (chi.cos(), chi.sin());
            for (j, h) in rao.iter().enumerate() {
                let z = cmul(*h, e);
                out[j] += c.amplitude_m * z.0;
                // d/dt Re(H a e^{iχ}) = Re(i ω_e H a e^{iχ}) = −ω_e a Im(H e^{iχ}).
                rate[j] -= c.amplitude_m * omega_e * z.1;
            }
        }
        DeckMotion {
            heave_m: self.heave_at_pad(out),
            roll_rad: out[1],
            pitch_rad: out[2],
            heave_rate_m_s: self.heave_at_pad(rate),
            roll_rate_rad_s: rate[1],
            pitch_rate_rad_s: rate[2],
        }
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::sea::spectrum::{G, SeaState, elevation};

    fn one(amplitude_m: f64, omega: f64, direction_rad: f64) -> Component {
        Component {
            amplitude_m,
            omega_rad_s: omega,
            wavenumber_rad_m: omega * omega / G,
            direction_rad,
            phase_rad: 0.3,
        }
    }

    #[test]
    fn at_resonance_each_mode_is_its_static_response_over_two_zeta() {
        let v = Vessel::default();
        for mode in 0..3 {
            let wn = 2.0 * PI / v.natural_periods_secs[mode];
            let (re, im) = v.amplification(mode, wn);
            // H(ω_n) = 1/(2iζ): purely imaginary, a quarter period behind, |H| = 1/(2ζ).
            assert!(re.abs() < 1e-12);
            assert!((im + 1.0 / (2.0 * v.damping_ratios[mode])).abs() < 1e-12);
            // The peak of |H| is at r = √(1 − 2ζ²), of height 1/(2ζ√(1 − ζ²)).
            let z = v.damping_ratios[mode];
            let (pr, pi) = v.amplification(mode, wn * (1.0 - 2.0 * z * z).sqrt());
            let peak = (pr * pr + pi * pi).sqrt();
            assert!((peak - 1.0 / (2.0 * z * (1.0 - z * z).sqrt())).abs() < 1e-10);
        }
        // A beam sea at the roll period: roll amplitude = k e^{−kT} g(kB/2) a / (2ζ_4).
        let w4 = 2.0 * PI / v.natural_periods_secs[1];
        let c = one(0.05, w4, PI / 2.0);
        let k = c.wavenumber_rad_m;
        let expected = 0.05 * k * (-k * v.draft_m).exp() * moment_factor(0.5 * k * v.beam_m)
            / (2.0 * v.damping_ratios[1]);
        let pose = VesselPose::default();
        let peak = (0..400)
            .map(|i| {
                v.deck_motion(&[c], &pose, 0.01 * f64::from(i))
                    .roll_rad
                    .abs()
            })
            .fold(0.0, f64::max);
        assert!((peak / expected - 1.0).abs() < 1e-3, "{peak} vs {expected}");
    }

    #[test]
    fn in_long_waves_the_hull_follows_the_surface() {
        // λ = 200 m against a 2 m hull: heave = elevation, pitch = −slope, roll = slope, within
        // 2 % (e^{−kT} = 0.994 and the oscillators' (ω/ω_n)² ≈ 0.006 are what remains; light
        // damping, since a damped oscillator lags by 2ζω/ω_n, 6 % of a radian at ζ = 0.4).
        let v = Vessel {
            damping_ratios: [0.02; 3],
            ..Vessel::default()
        };
        let omega = (2.0 * PI * G / 200.0).sqrt();
        for dir in [0.0, 0.7, PI / 2.0, 2.5] {
            let c = one(0.5, omega, dir);
            let pose = VesselPose {
                heading_rad: 0.2,
                ..VesselPose::default()
            };
            for t in [0.0, 1.3, 4.1] {
                let m = v.deck_motion(&[c], &pose, t);
                let z = elevation(&[c], t, 0.0, 0.0);
                assert!(
                    (m.heave_m - z).abs() < 2e-2 * 0.5,
                    "heave {} vs {z}",
                    m.heave_m
                );
                let h = 1e-4;
                let (sb, cb) = (0.2_f64).sin_cos();
                let slope_x = (elevation(&[c], t, h * cb, h * sb) - z) / h;
                let slope_y = (elevation(&[c], t, -h * sb, h * cb) - z) / h;
                let k = c.wavenumber_rad_m;
                assert!(
                    (m.pitch_rad + slope_x).abs() < 2e-2 * 0.5 * k,
                    "{} {slope_x}",
                    m.pitch_rad
                );
                assert!(
                    (m.roll_rad - slope_y).abs() < 2e-2 * 0.5 * k,
                    "{} {slope_y}",
                    m.roll_rad
                );
            }
        }
    }

    #[test]
    fn head_seas_do_not_roll_and_beam_seas_do_not_pitch() {
        let v = Vessel::default();
        let sea = SeaState {
            spreading_exponent: 0.0,
            directions: 1,
            direction_rad: 0.0,
            ..SeaState::default()
        };
        let comps = sea.realise(3).unwrap();
        for t in [0.5, 2.0, 7.7] {
            let head = v.deck_motion(
                &comps,
                &VesselPose {
                    heading_rad: PI,
                    ..Default::default()
                },
                t,
            );
            assert!(head.roll_rad.abs() < 1e-12 && head.pitch_rad.abs() > 0.0);
            let beam = v.deck_motion(
                &comps,
                &VesselPose {
                    heading_rad: PI / 2.0,
                    ..Default::default()
                },
                t,
            );
            assert!(beam.pitch_rad.abs() < 1e-12 && beam.roll_rad.abs() > 0.0);
        }
    }

    #[test]
    fn rates_are_the_time_derivatives_and_encounter_shifts_the_frequency() {
        let v = Vessel {
            pad_from_flotation_m: [0.6, -0.3],
            ..Vessel::default()
        };
        let comps = SeaState::default().realise(11).unwrap();
        let pose = VesselPose {
            position_m: [0.4, -0.2],
            heading_rad: 0.9,
            velocity_m_s: [0.0, 0.0],
        };
        let h = 1e-5;
        for t in [0.3, 3.3] {
            let (m, mp, mm) = (
                v.deck_motion(&comps, &pose, t),
                v.deck_motion(&comps, &pose, t + h),
                v.deck_motion(&comps, &pose, t - h),
            );
            let fd = |a: f64, b: f64| (a - b) / (2.0 * h);
            assert!((fd(mp.heave_m, mm.heave_m) - m.heave_rate_m_s).abs() < 1e-6);
            assert!((fd(mp.roll_rad, mm.roll_rad) - m.roll_rate_rad_s).abs() < 1e-6);
            assert!((fd(mp.pitch_rad, mm.pitch_rad) - m.pitch_rate_rad_s).abs() < 1e-6);
            // Lever arm: the pad's heave is the centre's minus x_b α plus y_b β.
            let mut at_centre = v.clone();
            at_centre.pad_from_flotation_m = [0.0, 0.0];
            let c = at_centre.deck_motion(&comps, &pose, t);
            assert!((m.heave_m - (c.heave_m - 0.6 * c.pitch_rad - 0.3 * c.roll_rad)).abs() < 1e-12);
        }
        // Heading into a single wave at speed U: the encounter frequency is ω + kU, seen
        // as the period of the pitch record.
        let w = 2.0 * PI / 2.5;
        let c = one(0.05, w, PI);
        let u = 0.8;
        let moving = VesselPose {
            velocity_m_s: [u, 0.0],
            ..VesselPose::default()
        };
        let we = w + c.wavenumber_rad_m * u;
        // Moving with the vessel: pitch(t) is a sinusoid of frequency ω_e.
        let pitch = |t: f64| {
            let p = VesselPose {
                position_m: [u * t, 0.0],
                ..moving
            };
            v.deck_motion(&[c], &p, t).pitch_rad
        };
        let period = 2.0 * PI / we;
        for t in [0.1, 0.77] {
            assert!((pitch(t) - pitch(t + period)).abs() < 1e-9);
        }
    }

    #[test]
    fn bad_vessels_name_the_field() {
        let v = Vessel {
            draft_m: -1.0,
            ..Vessel::default()
        };
        assert!(v.validate().unwrap_err().to_string().contains("draft_m"));
        let mut v = Vessel::default();
        v.damping_ratios[1] = f64::NAN;
        assert!(
            v.validate()
                .unwrap_err()
                .to_string()
                .contains("damping_ratios[1]")
        );
        let v = Vessel {
            pad_from_flotation_m: [5.0, 0.0],
            ..Vessel::default()
        };
        assert!(
            v.validate()
                .unwrap_err()
                .to_string()
                .contains("pad_from_flotation_m")
        );
    }
}
