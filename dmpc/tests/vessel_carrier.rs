//! The surface vessel as the platform's carrier (`platform.carrier = "usv"`, MODEL.md §2.2):
//! the world integrates Fossen's model, the agent's MPC commands its surge force and yaw
//! moment, and what cannot run on it yet says so by name.

#![allow(
    clippy::unwrap_used,
    clippy::field_reassign_with_default,
    clippy::float_cmp
)]

use dmpc::agent::CommandSource;
use dmpc::config::CarrierKind;
use dmpc::sim::{NoObserver, TrialSeeds, World};
use dmpc::{MapChoice, Outcome, Strategy, TrialConfig, run_trial};

fn on_the_vessel(strategy: Strategy) -> TrialConfig {
    let mut c = TrialConfig::default();
    c.strategy = strategy;
    c.platform.carrier = CarrierKind::Usv;
    c
}

#[test]
fn a_steady_surge_force_gives_the_speed_where_damping_balances_it() {
    // The steady state of M ν̇ = τ − C(ν)ν − D(ν)ν in pure surge (v = r = 0, N = 0, where
    // the Coriolis terms vanish): X = −X_u u − X_|u|u u², solved for u = 0.5 m/s.
    let mut c = on_the_vessel(Strategy::Cooperative);
    c.platform.usv.model.arena_half_width_m = 100.0;
    c.platform.start = [0.0, 0.0, 0.7];
    let m = c.platform.usv.model.clone();
    let u_star = 0.5;
    let x_force = -m.x_u_kg_per_s * u_star - m.x_uu_kg_per_m * u_star * u_star;
    let seeds = TrialSeeds::of(&c);
    let mut w = World::new(&c, &seeds).unwrap();
    let hover = c.multirotor.model.hover_input();
    let dt = c.sim_dt_secs;
    // Surge time constant (M_11 + ...) / |X_u| ≈ 1.1 s: 15 s is 13 of them.
    let steps = (15.0 / dt).round() as usize;
    for i in 0..steps {
        w.advance(i as f64 * dt, &hover, &[x_force, 0.0]);
    }
    assert!((w.nu_s[0] - u_star).abs() < 1e-4, "u = {}", w.nu_s[0]);
    assert!(
        w.nu_s[1].abs() < 1e-12 && w.nu_s[2].abs() < 1e-12,
        "{:?}",
        w.nu_s
    );
    assert!((w.x_s[2] - 0.7).abs() < 1e-12, "heading {}", w.x_s[2]);
    // Motion capture sees the body velocity turned into the world: u (cos ψ, sin ψ).
    let [_, carrier] = w.sense();
    let v = carrier.unwrap().velocity_mps;
    assert!((v[0] - u_star * 0.7f64.cos()).abs() < 1e-4, "{v:?}");
    assert!((v[1] - u_star * 0.7f64.sin()).abs() < 1e-4, "{v:?}");
    // The vessel's own velocity measurement has its configured noise, and nothing else.
    let mut w2 = World::new(&c, &seeds).unwrap();
    let n = 2000;
    let (mut sum, mut sq) = (0.0, 0.0);
    for _ in 0..n {
        let r = w2.measure_carrier_velocity()[2];
        sum += r;
        sq += r * r;
    }
    let sd = (sq / f64::from(n) - (sum / f64::from(n)).powi(2)).sqrt();
    let want = c.platform.usv.yaw_rate_noise_rad_s;
    assert!((sd / want - 1.0).abs() < 0.1, "{sd} vs {want}");
}

#[test]
fn the_vessel_lands_the_multirotor_and_its_mpc_never_fails() {
    for s in [Strategy::Cooperative, Strategy::Proposed] {
        let c = on_the_vessel(s);
        let r = run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap();
        if s == Strategy::Proposed {
            assert_eq!(r.outcome, Outcome::Success, "{s}: {}", r.reason());
        } else {
            // Cooperative does not time the harsh wave: it touches down, steep or not.
            assert!(
                matches!(r.outcome, Outcome::Success | Outcome::TooSteep),
                "{s}: {}",
                r.reason()
            );
        }
        assert_eq!(r.platform_solves.failures, 0, "{s}");
        if s == Strategy::Proposed {
            // The prescribed wave's tilt grows with x: the vessel too is sent where it is
            // least (λ_w* > 0), and goes there.
            assert!(r.platform_lambdas[0] > 0.0);
            assert!(r.platform_distance_m > 0.5, "{}", r.platform_distance_m);
            assert!(r.touchdown_world_m[0] < 0.5, "{:?}", r.touchdown_world_m);
        }
    }
}

#[test]
fn a_measurement_of_the_wrong_width_falls_back_to_the_safe_action() {
    let c = on_the_vessel(Strategy::Cooperative);
    let agents = dmpc::sim::build_agents(&c, &MapChoice::Oracle).unwrap();
    let mut p = agents.platform;
    assert_eq!(p.state_width(), 6);
    // A pose without the velocities: no solve, the safe action (zero thrust).
    let d = p.step(0.0, &[1.0, 1.0, 0.0]);
    assert_eq!(d.source, CommandSource::SafeAction);
    assert_eq!(d.input, [0.0, 0.0]);
    assert_eq!(p.stats().failures, 1);
    let d = p.step(0.1, &[1.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(d.source, CommandSource::Solver);
}

#[test]
fn a_bad_vessel_names_its_field() {
    let cases = [
        (
            "[platform]\ncarrier = \"usv\"\n[platform.usv.model]\nmass_kg = -1.0\n",
            "platform.usv.model.mass_kg",
        ),
        (
            "[platform]\ncarrier = \"usv\"\n[platform.usv.weights]\nr = [0.0, 1e-5]\n",
            "platform.usv.weights.r",
        ),
        (
            "[platform]\ncarrier = \"usv\"\n[platform.usv]\nyaw_rate_noise_rad_s = -0.1\n",
            "platform.usv.yaw_rate_noise_rad_s",
        ),
        (
            "[platform]\ncarrier = \"usv\"\nstart = [2.0, 0.0, 0.0]\n",
            "platform.start",
        ),
        ("[platform]\ncarrier = \"boat\"\n", "usv"),
    ];
    for (text, field) in cases {
        let e = TrialConfig::from_toml(text).unwrap_err().to_string();
        assert!(e.contains(field), "{text}: {e}");
    }
}

#[cfg(feature = "zenoh")]
#[test]
fn the_distributed_system_refuses_the_vessel_by_name() {
    let c = on_the_vessel(Strategy::Cooperative);
    let e = dmpc::distributed::run_world(
        &c,
        &dmpc::net::NetConfig::default(),
        dmpc::distributed::Timing::RealTime,
        &dmpc::distributed::Ros2Config::default(),
        &mut || {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("platform.carrier"), "{e}");
}

/// The platform's pose at the trial's last sample.
struct LastPose([f64; 3]);

impl dmpc::sim::TrialObserver for LastPose {
    fn sample(&mut self, s: &dmpc::sim::Sample) {
        self.0 = s.platform;
    }
}

#[test]
fn at_sea_the_vessel_turns_to_its_quiet_heading_before_the_landing() {
    use dmpc::sea::heading::{HEADING_MAP_ORDER, HeadingMap};
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/sea.toml"))
        .unwrap();
    let mut c = TrialConfig::from_toml(&text).unwrap();
    assert_eq!(c.platform.carrier, CarrierKind::Usv);
    c.sea.as_mut().unwrap().state.significant_height_m = 0.3;
    let sea = c.sea.clone().unwrap();
    let deck = dmpc::sea::Deck::build(&sea, TrialSeeds::of(&c).sea).unwrap();
    let start = [c.platform.start[0], c.platform.start[1]];
    let map = HeadingMap::fit(&deck, start, sea.heave_rate_weight, HEADING_MAP_ORDER)
        .unwrap()
        .unwrap();
    let (lo, hi) = map.range();
    let mut headings = Vec::new();
    for lambda_h in [None, Some(0.0)] {
        c.platform.lambda_h = lambda_h;
        let mut last = LastPose([0.0; 3]);
        let r = run_trial(&c, &MapChoice::Oracle, &mut last).unwrap();
        assert_eq!(r.outcome, Outcome::Success, "{lambda_h:?}: {}", r.reason());
        let f = map.value(last.0[2]);
        headings.push((
            last.0[2],
            (f - lo) / (hi - lo),
            r.platform_lambda_h,
            r.landing_allowed_secs,
        ));
    }
    let [
        (psi, rank, lambda_h, allowed),
        (psi0, rank0, lambda0, allowed0),
    ] = headings[..]
    else {
        unreachable!()
    };
    // With the heading term (λ_h* > 0) the vessel lies near its quietest heading at
    // touchdown, and "landing possible" waited for the turn; without it the vessel keeps
    // about its start heading (0), a worse one.
    eprintln!(
        "with the heading term: ψ = {psi:.2} (rank {rank:.2}), allowed at {allowed:.2} s; \
         without: ψ = {psi0:.2} (rank {rank0:.2}), allowed at {allowed0:.2} s"
    );
    assert!(lambda_h > 0.0 && lambda0 == 0.0);
    assert!(rank < 0.15, "ψ = {psi}: {rank} of the map's range");
    assert!(rank0 > rank + 0.2, "ψ = {psi0}: {rank0}");
    assert!(allowed > allowed0 + 1.0, "{allowed} vs {allowed0}");
}
