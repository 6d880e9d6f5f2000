//! The simulated world (MODEL.md §8): every `Δt` the multirotor `ẋ_m = f_m(x_m, u_m)`, the
//! carrier `q̇ = f_s(q, u_s)` and the pad advance by one RK4 step with the commands held;
//! touchdown is the first step at which the feet reach the pad plane
//! `z_pad(x, y) = c_z − (n_x (x − c_x) + n_y (y − c_y)) / n_z`; the sensors add their noise.

use std::collections::VecDeque;

use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

use super::error::SimError;
use super::metrics::{SolveTimeSummary, TrialResult};
use super::observer::Sample;
use super::outcome::{Outcome, Touchdown, classify_touchdown};
use super::sea_maps::check_record_covers;
use super::seeds::TrialSeeds;
use crate::agent::LandingPhase;
use crate::channel::{ChannelStats, standard_normal};
use crate::config::{CarrierKind, TrialConfig};
use crate::models::multirotor::NX as MR_NX;
use crate::models::{PadPlane, ServoPad, TiltingPad};
use crate::realism::{Actuation, MocapLink, ServoLink};
use crate::sea::deck::RaoCache;
use crate::sea::{Deck, DeckMotion, VesselPose};
use crate::wire::{Pose, Vehicle, quaternion_from_rpy};

#[derive(Debug)]
struct Noise {
    rng: ChaCha8Rng,
}

impl Noise {
    fn normal(&mut self, sd: f64) -> f64 {
        if sd == 0.0 {
            0.0
        } else {
            sd * standard_normal(&mut self.rng)
        }
    }
}

/// The vehicle sitting on the deck after contact with the realism model's `contact`
/// (motors off, carried by the contact point while it settles).
#[derive(Debug, Clone, Copy)]
struct Settling {
    /// The touchdown as it was at contact (its outcome is decided when settling ends).
    touchdown: Touchdown,
    /// The contact point in the pad's frame, m.
    local: [f64; 3],
    /// The contact point last step, world, m.
    point: [f64; 3],
    /// Its velocity last step, m/s.
    velocity: [f64; 3],
    /// Its acceleration, low-passed with the feet's compliance, m/s².
    acceleration: [f64; 3],
}

/// One step of the world's state kept for motion capture's latency.
#[derive(Debug, Clone, Copy)]
struct Snapshot {
    t_secs: f64,
    x_m: [f64; MR_NX],
    x_s: [f64; 3],
    nu_s: [f64; 3],
    u_s: [f64; 2],
}

/// The simulated world (MODEL.md §8): the multirotor, the carrier and the pad playing the
/// wave, their sensors, integrated on the fixed step with the commands held in between,
/// and the realism model's effects on top ([`crate::realism`]).
/// The in-process trial ([`run_trial`](super::run_trial)) and the simulator process of the distributed
/// system (`dmpc-cli world`) both run this.
#[derive(Debug)]
pub struct World {
    config: TrialConfig,
    noise: Noise,
    wave_offset_secs: f64,
    /// Multirotor state `[p, v, φ, θ]`.
    pub x_m: [f64; MR_NX],
    /// Carrier pose `[p_x, p_y, ψ]`.
    pub x_s: [f64; 3],
    /// The vessel carrier's body velocities `[u, v, r]` (m/s, m/s, rad/s; zero on the
    /// unicycle, whose speed is its command).
    pub nu_s: [f64; 3],
    /// Pad attitude `[α, β]`, rad.
    pub pad: [f64; 2],
    /// The pad controller's own position (the rate-limited command), before the servos'
    /// lag and backlash; equal to `pad` without the realism model's `servo`.
    pad_commanded: [f64; 2],
    servo: Option<ServoPad>,
    u_s: [f64; 2],
    linear_energy: f64,
    rotational_energy: f64,
    distance: f64,
    t_secs: f64,
    actuation: Actuation,
    mocap: MocapLink,
    servo_link: ServoLink,
    history: VecDeque<Snapshot>,
    settling: Option<Settling>,
    /// The deck's motion source under `[sea]` (none: the prescribed wave drives the pad).
    deck: Option<Deck>,
    /// The deck's motion at the pad now (zero without `[sea]`).
    deck_motion: DeckMotion,
    /// The sea's RAOs at the vessel's recent heading and velocity.
    rao_cache: RaoCache,
}

impl World {
    /// The world of `config` at its start, with the trial's seeds.
    ///
    /// # Errors
    /// [`SimError::Sea`] if the `[sea]` deck cannot be built (an unreadable record).
    pub fn new(config: &TrialConfig, seeds: &TrialSeeds) -> Result<Self, SimError> {
        let mut x_m = [0.0; MR_NX];
        x_m[..3].copy_from_slice(&config.multirotor.start_m);
        let deck = match &config.sea {
            Some(sea) => {
                let deck = Deck::build(sea, seeds.sea)?;
                check_record_covers(config, sea, &deck, seeds.wave_offset_secs)?;
                Some(deck)
            }
            None => None,
        };
        let mut world = Self {
            config: config.clone(),
            noise: Noise {
                rng: ChaCha8Rng::seed_from_u64(seeds.noise),
            },
            wave_offset_secs: seeds.wave_offset_secs,
            x_m,
            x_s: config.platform.start,
            nu_s: [0.0; 3],
            pad: [0.0; 2],
            pad_commanded: [0.0; 2],
            servo: config.pad.servo_frames.then(ServoPad::new),
            u_s: [0.0; 2],
            linear_energy: 0.0,
            rotational_energy: 0.0,
            distance: 0.0,
            t_secs: 0.0,
            actuation: Actuation::new(&config.realism, seeds.realism),
            mocap: MocapLink::new(&config.realism, seeds.realism),
            servo_link: ServoLink::new(&config.realism),
            history: VecDeque::new(),
            settling: None,
            deck,
            deck_motion: DeckMotion::default(),
            rao_cache: RaoCache::default(),
        };
        if let Some(deck) = &world.deck {
            // The deck at t = 0 (the carrier at rest at its start).
            let pose = world.vessel_pose();
            let t0 = world.t_wave_secs(0.0);
            world.deck_motion = deck.motion_cached(&mut world.rao_cache, &pose, t0);
            world.pad = world.deck_motion.attitude();
            world.pad_commanded = world.pad;
        }
        Ok(world)
    }

    /// The deck's heave, roll, pitch and rates at the pad now (all zero without `[sea]`).
    #[must_use]
    pub fn deck_motion(&self) -> DeckMotion {
        self.deck_motion
    }

    /// The deck's motion source (`[sea]`), if any.
    #[must_use]
    pub fn deck(&self) -> Option<&Deck> {
        self.deck.as_ref()
    }

    /// The wave clock at trial time `t_secs`, s.
    #[must_use]
    pub fn t_wave_secs(&self, t_secs: f64) -> f64 {
        t_secs + self.wave_offset_secs
    }

    /// Whether the multirotor sits on the deck, settling (realism `contact`): its motors
    /// are off and its commands no longer act.
    #[must_use]
    pub fn is_settling(&self) -> bool {
        self.settling.is_some()
    }

    /// The per-trial thrust coefficient of the realism model's `thrust_error` (1 without).
    #[must_use]
    pub fn thrust_gain(&self) -> f64 {
        self.actuation.thrust_gain()
    }

    /// Motion-capture frames lost so far (realism `mocap`), `[multirotor, carrier]`.
    #[must_use]
    pub fn frames_dropped(&self) -> [u64; 2] {
        self.mocap.dropped
    }

    /// The pose feedback: both bodies' poses with the sensors' noise (MODEL.md §8), as motion
    /// capture and the estimators would give them. The multirotor's orientation is
    /// `q(φ, θ, 0)`, the carrier's `q(0, 0, ψ)` at the deck height, with its velocity
    /// `(v cos ψ, v sin ψ, 0)` from the last command. With the realism model's `mocap`
    /// each pose is of the state its latency ago, and a lost frame is `None`.
    pub fn sense(&mut self) -> [Option<Pose>; 2] {
        let (x_m, x_s, nu_s, u_s) = if self.mocap.is_active() {
            let age = self.mocap.age_secs();
            let at = self.t_secs - age;
            let snap = self
                .history
                .iter()
                .rev()
                .find(|h| h.t_secs <= at + 1e-9)
                .or(self.history.front())
                .copied();
            snap.map_or((self.x_m, self.x_s, self.nu_s, self.u_s), |h| {
                (h.x_m, h.x_s, h.nu_s, h.u_s)
            })
        } else {
            (self.x_m, self.x_s, self.nu_s, self.u_s)
        };
        let carrier_velocity = self.carrier_velocity(&x_s, &nu_s, &u_s);
        let s = &self.config.sensing;
        let n = &mut self.noise;
        let x = &x_m;
        let mut p = [0.0; 3];
        let mut v = [0.0; 3];
        for i in 0..3 {
            p[i] = x[i] + n.normal(s.position_noise_m);
            v[i] = x[3 + i] + n.normal(s.velocity_noise_m_s);
        }
        let roll = x[6] + n.normal(s.attitude_noise_rad);
        let pitch = x[7] + n.normal(s.attitude_noise_rad);
        let multirotor = Pose {
            vehicle: Vehicle::Multirotor,
            position_m: p,
            orientation_wxyz: quaternion_from_rpy(roll, pitch, 0.0),
            velocity_mps: v,
        };
        let c = &x_s;
        let cx = c[0] + n.normal(s.position_noise_m);
        let cy = c[1] + n.normal(s.position_noise_m);
        let deck_z_offset = if self.deck.is_some() {
            self.deck_motion.heave_m + n.normal(s.position_noise_m)
        } else {
            0.0
        };
        let heading = c[2] + n.normal(s.attitude_noise_rad);
        let carrier = Pose {
            vehicle: Vehicle::Carrier,
            // The deck's height as motion capture sees it: heaving at sea, with the
            // sensor's noise (drawn only there, so the trials off the sea keep their
            // noise streams).
            position_m: [cx, cy, self.config.platform.deck_height_m + deck_z_offset],
            orientation_wxyz: quaternion_from_rpy(0.0, 0.0, heading),
            velocity_mps: [carrier_velocity[0], carrier_velocity[1], 0.0],
        };
        let arrive = [self.mocap.arrives(0), self.mocap.arrives(1)];
        [
            arrive[0].then_some(multirotor),
            arrive[1].then_some(carrier),
        ]
    }

    /// The platform's own measurement of its tilt for online learning: its position
    /// `[p_x, p_y]` and the squared tilt `φ_tilt²` (rad²) with the tilt sensor's noise
    /// (`tilt_noise_deg`, added to the tilt in degrees).
    pub fn measure_tilt(&mut self) -> ([f64; 2], f64) {
        let tilt = TiltingPad::tilt_rad(self.pad).to_degrees()
            + self.noise.normal(self.config.sensing.tilt_noise_deg);
        ([self.x_s[0], self.x_s[1]], tilt.to_radians().powi(2))
    }

    /// The vessel's pose now: the carrier's position, heading and velocity.
    #[must_use]
    pub fn vessel_pose(&self) -> VesselPose {
        VesselPose {
            position_m: [self.x_s[0], self.x_s[1]],
            heading_rad: self.x_s[2],
            velocity_m_s: self.carrier_velocity(&self.x_s, &self.nu_s, &self.u_s),
        }
    }

    /// The carrier's velocity in the world frame, m/s: the vessel's `R(ψ) [u, v]`, or the
    /// unicycle's last commanded speed along its heading, `v (cos ψ, sin ψ)`.
    fn carrier_velocity(&self, x_s: &[f64; 3], nu_s: &[f64; 3], u_s: &[f64; 2]) -> [f64; 2] {
        let (s, c) = x_s[2].sin_cos();
        match self.config.platform.carrier {
            CarrierKind::Unicycle => [u_s[0] * c, u_s[0] * s],
            CarrierKind::Usv => [nu_s[0] * c - nu_s[1] * s, nu_s[0] * s + nu_s[1] * c],
        }
    }

    /// The vessel's own measurement of its body velocities `[u, v, r]` now (its navigation
    /// filter's speeds and its gyro's yaw rate, with `platform.usv.speed_noise_m_s` and
    /// `yaw_rate_noise_rad_s`); on the unicycle `[0, 0, 0]` and no noise drawn.
    pub fn measure_carrier_velocity(&mut self) -> [f64; 3] {
        if self.config.platform.carrier != CarrierKind::Usv {
            return [0.0; 3];
        }
        let u = &self.config.platform.usv;
        let (sv, sr) = (u.speed_noise_m_s, u.yaw_rate_noise_rad_s);
        let n = &mut self.noise;
        [
            self.nu_s[0] + n.normal(sv),
            self.nu_s[1] + n.normal(sv),
            self.nu_s[2] + n.normal(sr),
        ]
    }

    /// The platform agent's measurement: the carrier's pose `meas_s` (as motion capture
    /// gave it), and on the vessel its own velocities now ([`Self::measure_carrier_velocity`]).
    pub fn carrier_measurement(&mut self, meas_s: &[f64; 3]) -> Vec<f64> {
        let mut x = meas_s.to_vec();
        if self.config.platform.carrier == CarrierKind::Usv {
            x.extend(self.measure_carrier_velocity());
        }
        x
    }

    /// The deck's own measurement of its motion (at sea): roll and pitch (rad) with the
    /// tilt sensor's noise (`sensing.tilt_noise_deg`), heave (m) with `sea.heave_noise_m`,
    /// heave rate (m/s) with `sea.heave_rate_noise_m_s`.
    pub fn measure_deck(&mut self) -> [f64; 4] {
        let m = self.deck_motion;
        let angle_sd = self.config.sensing.tilt_noise_deg.to_radians();
        let (heave_sd, rate_sd) = self
            .config
            .sea
            .as_ref()
            .map_or((0.0, 0.0), |s| (s.heave_noise_m, s.heave_rate_noise_m_s));
        [
            m.roll_rad + self.noise.normal(angle_sd),
            m.pitch_rad + self.noise.normal(angle_sd),
            m.heave_m + self.noise.normal(heave_sd),
            m.heave_rate_m_s + self.noise.normal(rate_sd),
        ]
    }

    /// The pad's plane now.
    #[must_use]
    pub fn plane(&self) -> PadPlane {
        plane_of(
            &self.x_s,
            self.pad,
            self.config.platform.deck_height_m + self.deck_motion.heave_m,
        )
    }

    /// Integrates one step from trial time `t_secs` with the commands `u_m`, `u_s` (the
    /// carrier clamped to the arena, the pad following the wave's command through its
    /// rate limit and quantum, or the firmware's frames, and the realism model's effects),
    /// and returns the touchdown if the feet reached the deck level in this step (with the
    /// realism model's `contact`, once the vehicle has settled on the deck or failed to).
    pub fn advance(&mut self, t_secs: f64, u_m: &[f64; 3], u_s: &[f64; 2]) -> Option<Touchdown> {
        let dt = self.config.sim_dt_secs;
        let plane_before = self.plane();
        if self.settling.is_none() {
            self.step_multirotor(t_secs, u_m, &plane_before);
        }
        self.step_platform(t_secs, u_s);
        self.t_secs = t_secs + dt;
        if self.mocap.is_active() {
            self.remember();
        }
        if self.settling.is_some() {
            return self.settle_step();
        }
        self.touchdown(t_secs, &plane_before)
    }

    /// The multirotor's step: the model with the command as the plant gets it.
    fn step_multirotor(&mut self, t_secs: f64, u_m: &[f64; 3], plane_before: &PadPlane) {
        let dt = self.config.sim_dt_secs;
        let mc = &self.config.multirotor;
        let mut xn = [0.0; MR_NX];
        if self.actuation.is_active() {
            let x = &self.x_m;
            let rotor_height = x[2] - plane_before.height_at(x[0], x[1]);
            let u = self.actuation.input(t_secs, dt, u_m, rotor_height);
            mc.model.step(&self.x_m, &u, dt, &mut xn);
            if self.actuation.has_air() {
                let a = self.actuation.air_acceleration(dt, &self.x_m[3..6]);
                for i in 0..3 {
                    xn[i] += 0.5 * a[i] * dt * dt;
                    xn[3 + i] += a[i] * dt;
                }
            }
        } else {
            mc.model.step(&self.x_m, u_m, dt, &mut xn);
        }
        self.x_m = xn;
    }

    /// The carrier's and the pad's step, and the energies.
    fn step_platform(&mut self, t_secs: f64, u_s: &[f64; 2]) {
        let dt = self.config.sim_dt_secs;
        let t_wave = self.t_wave_secs(t_secs);
        let (sn, kinetic_j) = self.step_carrier(u_s);
        self.distance += (sn[0] - self.x_s[0]).hypot(sn[1] - self.x_s[1]);
        self.x_s = sn;
        self.u_s = *u_s;
        let pad = self.pad;
        if let Some(deck) = &self.deck {
            // On a vessel the pad is the deck: it moves as the hull does.
            let pose = self.vessel_pose();
            self.deck_motion = deck.motion_cached(&mut self.rao_cache, &pose, t_wave + dt);
            self.pad = self.deck_motion.attitude();
            self.pad_commanded = self.pad;
            let rate = [
                self.deck_motion.pitch_rate_rad_s,
                self.deck_motion.roll_rate_rad_s,
            ];
            self.linear_energy += kinetic_j * dt;
            self.rotational_energy += self.config.pad.rotational_energy(rate) * dt;
            return;
        }
        let wave = &self.config.wave.model;
        let command = [wave.pitch_deg(self.x_s[0], t_wave + dt).to_radians(), 0.0];
        let commanded_next = match self.servo.as_mut() {
            Some(servo) => {
                // The host sends the wave's command every step (a non-finite one is not
                // sent); the firmware moves in whole frames.
                servo.command_rad(command[0], command[1]).ok();
                servo.advance_secs(dt);
                servo.position_rad()
            }
            None => self.config.pad.step(self.pad_commanded, command, dt),
        };
        self.pad_commanded = commanded_next;
        let pad_next = self.servo_link.step(commanded_next, dt);
        let rate = [(pad_next[0] - pad[0]) / dt, (pad_next[1] - pad[1]) / dt];
        self.pad = pad_next;
        self.linear_energy += kinetic_j * dt;
        self.rotational_energy += self.config.pad.rotational_energy(rate) * dt;
    }

    /// The carrier's step with the command `u_s` held: its next pose (clamped to the
    /// arena) and its kinetic energy, J. The unicycle's `½ m v²` of its command; the
    /// vessel's `½ νᵀMν` (with added mass), its velocity into a wall of the arena lost
    /// (the basin's fenders stop it).
    fn step_carrier(&mut self, u_s: &[f64; 2]) -> ([f64; 3], f64) {
        let dt = self.config.sim_dt_secs;
        let pc = &self.config.platform;
        let arena = pc.arena_half_width_m();
        match pc.carrier {
            CarrierKind::Unicycle => {
                let mut sn = [0.0; 3];
                pc.model.step(&self.x_s, u_s, dt, &mut sn);
                sn[0] = sn[0].clamp(-arena, arena);
                sn[1] = sn[1].clamp(-arena, arena);
                (sn, 0.5 * pc.model.mass_kg * u_s[0] * u_s[0])
            }
            CarrierKind::Usv => {
                let model = &pc.usv.model;
                let x = [
                    self.x_s[0],
                    self.x_s[1],
                    self.x_s[2],
                    self.nu_s[0],
                    self.nu_s[1],
                    self.nu_s[2],
                ];
                let mut xn = [0.0; 6];
                model.step(&x, u_s, dt, &mut xn);
                let clamped = [xn[0].clamp(-arena, arena), xn[1].clamp(-arena, arena)];
                if xn[0].abs() > arena || xn[1].abs() > arena {
                    xn[3] = 0.0;
                    xn[4] = 0.0;
                }
                self.nu_s = [xn[3], xn[4], xn[5]];
                ([clamped[0], clamped[1], xn[2]], model.kinetic_energy_j(&xn))
            }
        }
    }

    /// Keeps this step's state for motion capture's latency (as many steps as its
    /// longest latency spans, and two more).
    fn remember(&mut self) {
        let keep = (self.mocap.max_age_secs() / self.config.sim_dt_secs).ceil() as usize + 2;
        while self.history.len() >= keep {
            self.history.pop_front();
        }
        self.history.push_back(Snapshot {
            t_secs: self.t_secs,
            x_m: self.x_m,
            x_s: self.x_s,
            nu_s: self.nu_s,
            u_s: self.u_s,
        });
    }

    /// The touchdown check after a flying step from `t_secs`.
    fn touchdown(&mut self, t_secs: f64, plane_before: &PadPlane) -> Option<Touchdown> {
        let dt = self.config.sim_dt_secs;
        let mc = &self.config.multirotor;
        let z_d = self.config.platform.deck_height_m;
        let x_m = &self.x_m;
        let plane = self.plane();
        let half_side = 0.5 * self.config.pad.side_m;
        let feet = [x_m[0], x_m[1], x_m[2] - mc.feet_offset_m];
        let surface = plane.height_at(feet[0], feet[1]);
        let on_pad_point = [feet[0], feet[1], surface];
        let local = plane.to_pad_frame(on_pad_point);
        let inside = local[0].abs() <= half_side && local[1].abs() <= half_side;
        let tilt_rad = TiltingPad::tilt_rad(self.pad);
        if inside && feet[2] <= surface {
            if self.config.realism.contact.is_none() {
                let surface_rate = (surface - plane_before.height_at(feet[0], feet[1])) / dt;
                let speed = surface_rate - x_m[5];
                return Some(Touchdown {
                    outcome: classify_touchdown(&self.config.touchdown, speed, tilt_rad),
                    world_m: on_pad_point,
                    pad_m: [local[0], local[1]],
                    speed_m_s: speed,
                    tilt_rad,
                    t_secs: t_secs + dt,
                });
            }
            // The contact point's velocity with the deck, and the speed along the normal.
            let local = [local[0], local[1], 0.0];
            let point = plane.from_pad_frame(local);
            let before = plane_before.from_pad_frame(local);
            let velocity = [0, 1, 2].map(|i| (point[i] - before[i]) / dt);
            let n = plane.normal();
            let speed: f64 = (0..3).map(|i| (velocity[i] - x_m[3 + i]) * n[i]).sum();
            let touchdown = Touchdown {
                outcome: Outcome::Success,
                world_m: point,
                pad_m: [local[0], local[1]],
                speed_m_s: speed,
                tilt_rad,
                t_secs: t_secs + dt,
            };
            if speed > self.config.touchdown.max_speed_m_s {
                return Some(Touchdown {
                    outcome: Outcome::TooFast,
                    ..touchdown
                });
            }
            self.settling = Some(Settling {
                touchdown,
                local,
                point,
                velocity,
                acceleration: [0.0; 3],
            });
            self.ride(point, velocity);
            None
        } else if !inside && feet[2] <= z_d + self.deck_motion.heave_m {
            Some(Touchdown {
                outcome: Outcome::MissedPad,
                world_m: feet,
                pad_m: [local[0], local[1]],
                speed_m_s: -x_m[5],
                tilt_rad,
                t_secs: t_secs + dt,
            })
        } else {
            None
        }
    }

    /// The vehicle carried by the deck: its feet at the contact point `point`, level with
    /// the world (attitude zero), moving with it.
    fn ride(&mut self, point: [f64; 3], velocity: [f64; 3]) {
        let l_f = self.config.multirotor.feet_offset_m;
        self.x_m = [
            point[0],
            point[1],
            point[2] + l_f,
            velocity[0],
            velocity[1],
            velocity[2],
            0.0,
            0.0,
        ];
    }

    /// One step on the deck (realism `contact`): the force the deck must supply to carry
    /// the vehicle, `f = a_c − g`, against the friction cone and the footprint; the end
    /// of the landing once settled or failed.
    fn settle_step(&mut self) -> Option<Touchdown> {
        let dt = self.config.sim_dt_secs;
        let contact = self.config.realism.contact.clone()?;
        let plane = self.plane();
        let mut st = self.settling?;
        let point = plane.from_pad_frame(st.local);
        let velocity = [0, 1, 2].map(|i| (point[i] - st.point[i]) / dt);
        let raw = [0, 1, 2].map(|i| (velocity[i] - st.velocity[i]) / dt);
        let g = crate::realism::lag_gain(dt, contact.compliance_secs);
        for i in 0..3 {
            st.acceleration[i] += g * (raw[i] - st.acceleration[i]);
        }
        st.point = point;
        st.velocity = velocity;
        self.settling = Some(st);
        self.ride(point, velocity);

        let gravity = self.config.multirotor.model.gravity;
        let f = [
            st.acceleration[0],
            st.acceleration[1],
            st.acceleration[2] + gravity,
        ];
        let n = plane.normal();
        let f_n: f64 = (0..3).map(|i| f[i] * n[i]).sum();
        let f_t = (0..3)
            .map(|i| (f[i] - f_n * n[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let outcome = if f_n <= 0.0 {
            Some(Outcome::ThrownOff)
        } else if f_t > f_n * contact.footprint_half_width_m / contact.com_height_m {
            Some(Outcome::TippedOver)
        } else if f_t > self.config.touchdown.friction * f_n {
            Some(Outcome::Slipped)
        } else if self.t_secs >= st.touchdown.t_secs + contact.settle_secs - 1e-9 {
            Some(Outcome::Success)
        } else {
            None
        };
        outcome.map(|outcome| Touchdown {
            outcome,
            ..st.touchdown
        })
    }

    /// A snapshot at trial time `t_secs` with the agents' goals and phase.
    #[must_use]
    pub fn sample(
        &self,
        t_secs: f64,
        multirotor_goal: [f64; 3],
        platform_goal: [f64; 2],
        phase: LandingPhase,
    ) -> Sample {
        let x_m = &self.x_m;
        Sample {
            t_secs,
            multirotor: *x_m,
            platform: self.x_s,
            pad: self.pad,
            tilt_deg: TiltingPad::tilt_rad(self.pad).to_degrees(),
            height_above_deck_m: x_m[2]
                - self.config.multirotor.feet_offset_m
                - self.plane().height_at(x_m[0], x_m[1]),
            multirotor_goal,
            platform_goal,
            phase,
            deck_heave_m: self.deck_motion.heave_m,
        }
    }

    /// The world's part of the trial's metrics, ended at trial time `t_end_secs` by
    /// `touchdown` (or the time limit); the agents' parts (solves, messages, aborts, the
    /// time landing was allowed, λ) are left at their defaults for the caller.
    #[must_use]
    pub fn result(&self, touchdown: Option<&Touchdown>, t_end_secs: f64) -> TrialResult {
        let c = &self.config;
        let dt = c.sim_dt_secs;
        let nan3 = [f64::NAN; 3];
        TrialResult {
            strategy: c.strategy.name().to_owned(),
            seed: c.seed,
            platform_start: [c.platform.start[0], c.platform.start[1]],
            wave_amplitude_deg: c.wave.model.amplitude_deg,
            wave_offset_secs: self.wave_offset_secs,
            outcome: touchdown.map_or(Outcome::TimedOut, |t| t.outcome),
            success: touchdown.is_some_and(|t| t.outcome.is_success()),
            touchdown_tilt_deg: touchdown.map_or(f64::NAN, |t| t.tilt_rad.to_degrees()),
            touchdown_time_secs: touchdown.map_or(f64::NAN, |t| t.t_secs),
            touchdown_world_m: touchdown.map_or(nan3, |t| t.world_m),
            touchdown_pad_m: touchdown.map_or([f64::NAN; 2], |t| t.pad_m),
            touchdown_speed_m_s: touchdown.map_or(f64::NAN, |t| t.speed_m_s),
            landing_allowed_secs: f64::NAN,
            aborts: 0,
            gave_up: None,
            stale_goal_periods: 0,
            mean_linear_energy_j: self.linear_energy / t_end_secs.max(dt),
            mean_rotational_energy_j: self.rotational_energy / t_end_secs.max(dt),
            platform_distance_m: self.distance,
            multirotor_solves: SolveTimeSummary::default(),
            platform_solves: SolveTimeSummary::default(),
            messages_to_platform: ChannelStats::default(),
            messages_to_multirotor: ChannelStats::default(),
            messages_rejected: 0,
            messages_malformed: 0,
            messages_unknown_sender: 0,
            platform_lambdas: [f64::NAN; 2],
            platform_lambda_h: 0.0,
            sim_duration_secs: t_end_secs,
        }
    }
}

fn plane_of(x_s: &[f64; 3], pad: [f64; 2], deck_height_m: f64) -> PadPlane {
    PadPlane {
        centre: [x_s[0], x_s[1], deck_height_m],
        heading_rad: x_s[2],
        attitude: pad,
    }
}
