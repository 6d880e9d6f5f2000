//! Each effect of the realism model acts, and by the amount its formula says: the world
//! stepped with scripted commands (no MPC), against closed forms.

#![allow(
    clippy::unwrap_used,
    clippy::float_cmp,
    clippy::field_reassign_with_default
)]

use dmpc::TrialConfig;
use dmpc::realism::{
    ActuatorLag, CommandLatency, DeckContact, GroundEffect, Mocap, RealismConfig, Servo,
    ThrustError, ground_effect_ratio,
};
use dmpc::sim::{Outcome, Touchdown, TrialSeeds, World};

const DT: f64 = 1e-3;

/// A trial configuration with noiseless sensing, the wave clock at zero, the carrier at
/// `(x, 1)` and the multirotor above the pad's centre at `height_m` above the deck.
fn config(realism: RealismConfig, amplitude_deg: f64, x: f64, height_m: f64) -> TrialConfig {
    let mut c = TrialConfig::default();
    c.realism = realism;
    c.wave.random_phase = false;
    c.wave.phase_offset_secs = 0.0;
    c.wave.model.amplitude_deg = amplitude_deg;
    c.sensing.position_noise_m = 0.0;
    c.sensing.velocity_noise_m_s = 0.0;
    c.sensing.attitude_noise_rad = 0.0;
    c.platform.start = [x, 1.0, 0.0];
    let deck = c.platform.deck_height_m;
    c.multirotor.start_m = [x, 1.0, deck + c.multirotor.feet_offset_m + height_m];
    c.validate().unwrap();
    c
}

fn world(c: &TrialConfig) -> World {
    World::new(c, &TrialSeeds::of(c)).unwrap()
}

/// Steps until touchdown (or `max_steps`) with the command `u(t)`; the touchdown and the
/// world's time at the end.
fn fly(w: &mut World, max_steps: u32, u: impl Fn(f64) -> [f64; 3]) -> (Option<Touchdown>, f64) {
    for i in 0..max_steps {
        let t = f64::from(i) * DT;
        if let Some(td) = w.advance(t, &u(t), &[0.0, 0.0]) {
            return (Some(td), t + DT);
        }
    }
    (None, f64::from(max_steps) * DT)
}

fn g() -> f64 {
    TrialConfig::default().multirotor.model.gravity
}

#[test]
fn the_actuator_lag_delays_the_thrust_as_a_first_order_lag() {
    let tau = 0.03;
    let realism = RealismConfig {
        actuator_lag: Some(ActuatorLag {
            time_constant_secs: tau,
        }),
        ..RealismConfig::ideal()
    };
    let c = config(realism, 0.0, 0.0, 1.0);
    let mut w = world(&c);
    // Hover is held until t = 0, then the thrust steps up by 1 m/s²:
    // v_z(t) = t − τ (1 − e^{−t/τ}).
    w.advance(0.0, &[0.0, 0.0, g()], &[0.0, 0.0]);
    let v0 = w.x_m[5];
    assert!(v0.abs() < 1e-12);
    let n = 200;
    for i in 1..=n {
        w.advance(f64::from(i) * DT, &[0.0, 0.0, g() + 1.0], &[0.0, 0.0]);
    }
    let t = f64::from(n) * DT;
    let expected = t - tau * (1.0 - (-t / tau).exp());
    assert!(
        (w.x_m[5] - expected).abs() < 2e-3,
        "{} vs {expected}",
        w.x_m[5]
    );
    // Without the lag the velocity is t exactly.
    let mut ideal = world(&config(RealismConfig::ideal(), 0.0, 0.0, 1.0));
    for i in 0..n {
        ideal.advance(f64::from(i) * DT, &[0.0, 0.0, g() + 1.0], &[0.0, 0.0]);
    }
    assert!((ideal.x_m[5] - t).abs() < 1e-9);
}

#[test]
fn the_thrust_error_scales_the_thrust_and_the_battery_sags() {
    let (e, sag) = (0.03, 0.02);
    let realism = RealismConfig {
        thrust_error: Some(ThrustError {
            max_gain_error: e,
            sag_per_min: sag,
        }),
        ..RealismConfig::ideal()
    };
    let c = config(realism, 0.0, 0.0, 1.0);
    let mut w = world(&c);
    let k = w.thrust_gain();
    assert!((1.0 - e..=1.0 + e).contains(&k) && k != 1.0, "{k}");
    let n = 1000;
    for i in 0..n {
        w.advance(f64::from(i) * DT, &[0.0, 0.0, g()], &[0.0, 0.0]);
    }
    // v_z(1 s) = ∫₀¹ (k (1 − s t / 60) − 1) g dt, the integrand held over each step.
    let expected: f64 = (0..n)
        .map(|i| (k * (1.0 - sag * f64::from(i) * DT / 60.0) - 1.0) * g() * DT)
        .sum();
    assert!(
        (w.x_m[5] - expected).abs() < 1e-9,
        "{} vs {expected}",
        w.x_m[5]
    );
    // Seeds draw different coefficients.
    let mut other = c.clone();
    other.seed = 1;
    assert_ne!(world(&other).thrust_gain(), k);
}

#[test]
fn the_command_latency_shifts_the_touchdown_time_by_the_latency() {
    let latency = 0.05;
    let realism = RealismConfig {
        command_latency: Some(CommandLatency {
            latency_secs: latency,
            jitter_secs: 0.0,
        }),
        ..RealismConfig::ideal()
    };
    // Hover until 0.1 s, then fall at 2 m/s² below hover onto a level deck.
    let u = |t: f64| {
        if t < 0.1 {
            [0.0, 0.0, g()]
        } else {
            [0.0, 0.0, g() - 2.0]
        }
    };
    let (ideal, _) = fly(
        &mut world(&config(RealismConfig::ideal(), 0.0, 0.0, 0.2)),
        5000,
        u,
    );
    let (late, _) = fly(&mut world(&config(realism, 0.0, 0.0, 0.2)), 5000, u);
    let (ideal, late) = (ideal.unwrap(), late.unwrap());
    let shift = late.t_secs - ideal.t_secs;
    assert!((shift - latency).abs() <= 1.5 * DT, "{shift}");
}

#[test]
fn ground_effect_lifts_a_hovering_vehicle_by_the_cheeseman_bennett_ratio() {
    let r = 0.0235;
    let realism = RealismConfig {
        ground_effect: Some(GroundEffect { rotor_radius_m: r }),
        ..RealismConfig::ideal()
    };
    // Rotors at z = l_f + 0.02 above a level deck.
    let c = config(realism, 0.0, 0.0, 0.02);
    let z = c.multirotor.start_m[2] - c.platform.deck_height_m;
    let mut w = world(&c);
    w.advance(0.0, &[0.0, 0.0, g()], &[0.0, 0.0]);
    let accel = w.x_m[5] / DT;
    let expected = (ground_effect_ratio(r, z) - 1.0) * g();
    assert!(expected > 0.05, "{expected}");
    assert!(
        (accel - expected).abs() < 1e-9 * expected.max(1.0),
        "{accel} vs {expected}"
    );
    // High above the deck the boost is gone.
    let mut high = world(&config(c.realism.clone(), 0.0, 0.0, 1.0));
    high.advance(0.0, &[0.0, 0.0, g()], &[0.0, 0.0]);
    assert!(high.x_m[5].abs() / DT < 1e-3 * g());
}

#[test]
fn motion_capture_delivers_the_state_its_latency_ago_and_loses_frames() {
    let latency = 0.007;
    let realism = RealismConfig {
        mocap: Some(Mocap {
            latency_secs: latency,
            jitter_secs: 0.0,
            drop_fraction: 0.0,
            mean_gap_frames: 1.0,
        }),
        ..RealismConfig::ideal()
    };
    let c = config(realism, 0.0, 0.0, 1.0);
    let mut w = world(&c);
    let mut heights = Vec::new();
    for i in 0..100 {
        w.advance(f64::from(i) * DT, &[0.0, 0.0, g() - 3.0], &[0.0, 0.0]);
        heights.push(w.x_m[2]);
    }
    let [m, _] = w.sense();
    let sensed = m.unwrap().position_m[2];
    // Now is step 100 (heights[99]); 7 ms ago is heights[92].
    assert_eq!(sensed, heights[92]);
    assert_ne!(sensed, heights[99]);

    let mut lossy = c.clone();
    lossy.realism.mocap.as_mut().unwrap().drop_fraction = 0.1;
    lossy.realism.mocap.as_mut().unwrap().mean_gap_frames = 3.0;
    let mut w = world(&lossy);
    let n = 20_000;
    let lost = (0..n).filter(|_| w.sense()[0].is_none()).count();
    let fraction = lost as f64 / f64::from(n);
    assert!((fraction - 0.1).abs() < 0.02, "{fraction}");
    assert_eq!(w.frames_dropped()[0], lost as u64);
}

/// The pad's pitch over 3 s at `(1, 1)` in a wave of amplitude `a`.
fn pad_pitch(realism: RealismConfig, a: f64) -> Vec<f64> {
    let c = config(realism, a, 1.0, 1.0);
    let mut w = world(&c);
    (0..3000)
        .map(|i| {
            w.advance(f64::from(i) * DT, &[0.0, 0.0, g()], &[0.0, 0.0]);
            w.pad[0]
        })
        .collect()
}

#[test]
fn the_servo_lags_the_pad_and_its_backlash_holds_half_a_band_behind() {
    // A calm wave at (1, 1): 2.3 · 4.5 = 10.35° at ω = π rad/s, under the rate limit.
    let ideal = pad_pitch(RealismConfig::ideal(), 2.3);
    let tau = 0.05;
    let lagged = pad_pitch(
        RealismConfig {
            servo: Some(Servo {
                time_constant_secs: tau,
                backlash_deg: 0.0,
            }),
            ..RealismConfig::ideal()
        },
        2.3,
    );
    // A first-order lag at ω: amplitude × 1/√(1 + (ωτ)²), over the last period.
    let w = std::f64::consts::PI;
    let peak = |v: &[f64]| v[1000..].iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let ratio = peak(&lagged) / peak(&ideal);
    let expected = 1.0 / (1.0 + (w * tau).powi(2)).sqrt();
    assert!((ratio - expected).abs() < 0.01, "{ratio} vs {expected}");
    // The lag's delay atan(ωτ)/ω ≈ 50 ms: the lagged pad crosses zero later (the ideal
    // pad moves in 0.5° quanta, 15 ms apart at the crossing's 32°/s: ±8 ms).
    let crossing = |v: &[f64]| (1500..3000).find(|&i| v[i - 1] * v[i] <= 0.0).unwrap();
    let delay = (crossing(&lagged) as f64 - crossing(&ideal) as f64) * DT;
    let expected = (w * tau).atan() / w;
    assert!((delay - expected).abs() < 0.008, "{delay} vs {expected}");

    let b = 1.0;
    let backlash = pad_pitch(
        RealismConfig {
            servo: Some(Servo {
                time_constant_secs: 0.0,
                backlash_deg: b,
            }),
            ..RealismConfig::ideal()
        },
        2.3,
    );
    let worst = ideal
        .iter()
        .zip(&backlash)
        .map(|(a, c)| (a - c).abs())
        .fold(0.0f64, f64::max);
    assert!(
        (worst.to_degrees() - 0.5 * b).abs() < 1e-6,
        "{}",
        worst.to_degrees()
    );
}

fn contact() -> DeckContact {
    RealismConfig::testbed().contact.unwrap()
}

#[test]
fn on_a_moving_deck_it_settles_in_calm_waves_and_slips_in_harsh_ones() {
    let settle = contact().settle_secs;
    let realism = RealismConfig {
        contact: Some(contact()),
        ..RealismConfig::ideal()
    };
    let descend = |_t: f64| [0.0, 0.0, g() - 0.5];

    // Calm (10.35° at most at x = 1): on the pad, settled after `settle_secs`.
    let mut w = world(&config(realism.clone(), 2.3, 1.0, 0.005));
    let (td, t_end) = fly(&mut w, 5000, descend);
    let td = td.unwrap();
    assert_eq!(td.outcome, Outcome::Success);
    assert!(
        (t_end - (td.t_secs + settle)).abs() <= 1.5 * DT,
        "{t_end} {}",
        td.t_secs
    );
    // At the pad's centre the deck does not move along its normal: v_n = −v_z cos φ.
    let fall = (2.0 * 0.5 * 0.005f64).sqrt();
    assert!(
        (td.speed_m_s - fall * td.tilt_rad.cos()).abs() < 0.01,
        "{} vs {}",
        td.speed_m_s,
        fall * td.tilt_rad.cos()
    );

    // Harsh (36° at x = 1): it touches down below the friction limit and slides while
    // the tilt grows past it; the ideal contact calls the same touchdown a success.
    let mut w = world(&config(realism, 8.0, 1.0, 0.005));
    let (td, t_end) = fly(&mut w, 5000, descend);
    let td = td.unwrap();
    assert!(td.tilt_rad.tan() < 0.3, "{}", td.tilt_rad.to_degrees());
    assert_eq!(td.outcome, Outcome::Slipped);
    assert!(t_end < td.t_secs + settle);
    // It slid once tan φ passed μ_s (the centre of a rotating pad has no acceleration).
    assert!((w.plane().normal()[2].acos().tan() - 0.3).abs() < 0.02);
    let (ideal, _) = fly(
        &mut world(&config(RealismConfig::ideal(), 8.0, 1.0, 0.005)),
        5000,
        descend,
    );
    assert_eq!(ideal.unwrap().outcome, Outcome::Success);
}

#[test]
fn a_touchdown_faster_along_the_normal_than_the_limit_bounces() {
    let realism = RealismConfig {
        contact: Some(contact()),
        ..RealismConfig::ideal()
    };
    // Free fall from 2 cm: 0.63 m/s at the deck, above 0.5 m/s.
    let (td, _) = fly(&mut world(&config(realism, 0.0, 0.0, 0.02)), 5000, |_| {
        [0.0, 0.0, 0.0]
    });
    let td = td.unwrap();
    assert_eq!(td.outcome, Outcome::TooFast);
    assert!(
        (td.speed_m_s - (2.0 * g() * 0.02).sqrt()).abs() < 0.02,
        "{}",
        td.speed_m_s
    );
}
