//! The simulated vehicles behind the hardware traits: one small world that integrates
//! dmpc's multirotor and unicycle models (MODEL.md §2.1, §2.2, RK4 at the trial's `sim_dt_secs`)
//! from the commands actually sent through [`CrazyflieLink`] and [`GroundLink`], and
//! produces motion-capture poses through [`PoseSource`] at the trial's sensing rate:
//!
//! ```text
//! multirotor  x = [p, v, φ, θ], u = [φ_c, θ_c, T]:
//!   ṗ = v,  v̇x = T cos φ sin θ − d_x v_x,  v̇y = −T sin φ − d_y v_y,
//!   v̇z = T cos φ cos θ − g − d_z v_z,  φ̇ = (k_φ φ_c − φ) / τ_φ,  θ̇ = (k_θ θ_c − θ) / τ_θ
//! unicycle    x = [p_x, p_y, ψ], u = [v, ω]:
//!   ṗx = v cos ψ,  ṗy = v sin ψ,  ψ̇ = ω
//! ```
//!
//! * [`SimCrazyflie`] inverts the commander's units: roll and pitch from degrees,
//!   `T = ThrustMap::thrust_mps2(thrust)` (the inverse of the thrust mapping), thrust 0 or a
//!   STOP is no thrust at all; like the firmware's commander, the vehicle levels 0.5 s after
//!   the last setpoint and its motors stop after 2 s.
//! * [`SimGround`] holds `(v, ω)` until the next command (the robot's base controller).
//! * [`SimPoses`] hands out the poses of both bodies in time order (exact: the
//!   simulator's sensing noise is not applied, so the finite-difference velocity is clean).
//! * [`SimClock`] is the loop's clock: sleeping until `t` integrates the world up to `t`,
//!   so a trial runs faster than real time. The pad's attitude comes from the pad
//!   emulator's own servo model, advanced to the world's time through an
//!   [`EmulatorHandle`] (the emulator runs on [`EmulatorClock::Manual`]), so the real
//!   driver, serial port and firmware model sit in the loop, in lockstep.
//!
//! Contact: when the feet (`l_f` below the reference point) reach the pad's tilted surface
//! inside its footprint, or the floor (z = 0), the vehicle rests there (velocity zero,
//! attitude level) and the first contact is recorded ([`Contact`]).
//!
//! [`EmulatorClock::Manual`]: hw::emulator::EmulatorClock::Manual

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;
use std::time::Duration;

use dmpc::TrialConfig;
use dmpc::models::multirotor::NX as MR_NX;
use dmpc::models::{PadPlane, TiltingPad};
use dmpc::sim::Periodic;
use hw::HwError;
use hw::crazyflie::{CrazyflieLink, RpytSetpoint, ThrustMap};
use hw::emulator::EmulatorHandle;
use hw::ground::GroundLink;
use hw::pose::{PoseSample, PoseSource, quaternion_from_rpy};

use super::rig::Clock;

/// The first contact of the multirotor with the pad or the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// World time, s.
    pub t_secs: f64,
    /// Where the feet touched, world, m.
    pub point_m: [f64; 3],
    /// Whether on the pad (else the floor).
    pub on_pad: bool,
    /// Vertical speed relative to the surface, m/s (positive downward).
    pub speed_m_s: f64,
    /// Pad tilt at contact, rad.
    pub tilt_rad: f64,
}

/// Everything the simulated links received, with the world time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CommandLog {
    /// Every Crazyflie setpoint.
    pub setpoints: Vec<(f64, RpytSetpoint)>,
    /// Crazyflie STOPs.
    pub stops: Vec<f64>,
    /// Every ground command `(v, ω)`.
    pub ground: Vec<(f64, [f64; 2])>,
}

/// Faults to inject (tests, demonstrations).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WorldFaults {
    /// From this world time on, no pose of the multirotor arrives.
    pub multirotor_poses_stop_at: Option<f64>,
    /// From `t0` to `t1` (world time, s) the multirotor is pushed by a horizontal
    /// acceleration `[ax, ay]` (m/s², a gust): `(t0, t1, [ax, ay])`.
    pub gust: Option<(f64, f64, [f64; 2])>,
    /// From this world time on, the Crazyflie's radio delivers nothing (every send and
    /// STOP fails).
    pub radio_dead_from: Option<f64>,
    /// From this world time on, the ground robot's link fails; the robot's own base
    /// controller stops it 0.5 s after its last command.
    pub ground_dead_from: Option<f64>,
}

/// The simulated world.
#[derive(Debug)]
pub struct World {
    config: TrialConfig,
    thrust: ThrustMap,
    pad: Option<EmulatorHandle>,
    t: f64,
    x_m: [f64; MR_NX],
    x_s: [f64; 3],
    u_m: [f64; 3],
    u_s: [f64; 2],
    pad_attitude: [f64; 2],
    poses: VecDeque<PoseSample>,
    /// The pose feedback's schedule (the simulator's, [`Periodic`]) and its next sample.
    pose_clock: Periodic,
    next_pose: u64,
    resting: bool,
    contact: Option<Contact>,
    last_setpoint_t: Option<f64>,
    last_ground_t: f64,
    /// Commands received.
    pub log: CommandLog,
    /// Faults to inject.
    pub faults: WorldFaults,
    /// Bodies of the two vehicles' poses `[multirotor, platform]`.
    pub bodies: [u8; 2],
    /// Battery voltage the simulated Crazyflie reports, V.
    pub battery_volts: f64,
}

/// The world, shared by the simulated links and the clock.
pub type SharedWorld = Rc<RefCell<World>>;

impl World {
    /// A world at the trial's starts (multirotor hovering at `multirotor.start_m`, carrier
    /// at `platform.start`), the multirotor's motors off, the pad attitude from `pad` (or
    /// level without it).
    #[must_use]
    pub fn new(config: &TrialConfig, thrust: ThrustMap, pad: Option<EmulatorHandle>) -> Self {
        let mut x_m = [0.0; MR_NX];
        x_m[..3].copy_from_slice(&config.multirotor.start_m);
        Self {
            config: config.clone(),
            thrust,
            pad,
            t: 0.0,
            x_m,
            x_s: config.platform.start,
            u_m: config.multirotor.model.hover_input(),
            u_s: [0.0; 2],
            pad_attitude: [0.0; 2],
            poses: VecDeque::new(),
            pose_clock: Periodic::new(config.sensing.rate_hz, config.sim_dt_secs, 0),
            next_pose: 0,
            resting: false,
            contact: None,
            last_setpoint_t: None,
            last_ground_t: 0.0,
            log: CommandLog::default(),
            faults: WorldFaults::default(),
            bodies: [0, 1],
            battery_volts: 4.1,
        }
    }

    /// Shares it.
    #[must_use]
    pub fn shared(self) -> SharedWorld {
        Rc::new(RefCell::new(self))
    }

    /// World time, s.
    #[must_use]
    pub fn now(&self) -> f64 {
        self.t
    }

    /// The multirotor's state `[p, v, φ, θ]`.
    #[must_use]
    pub fn multirotor(&self) -> [f64; MR_NX] {
        self.x_m
    }

    /// Moves the multirotor (a test's set-up).
    pub fn set_multirotor(&mut self, x: [f64; MR_NX]) {
        self.x_m = x;
        self.resting = false;
    }

    /// The carrier `[px, py, ψ]`.
    #[must_use]
    pub fn platform(&self) -> [f64; 3] {
        self.x_s
    }

    /// The pad's attitude `[α, β]`, rad.
    #[must_use]
    pub fn pad_attitude(&self) -> [f64; 2] {
        self.pad_attitude
    }

    /// The first contact, if any.
    #[must_use]
    pub fn contact(&self) -> Option<Contact> {
        self.contact
    }

    fn plane(&self) -> PadPlane {
        PadPlane {
            centre: [self.x_s[0], self.x_s[1], self.config.platform.deck_height_m],
            heading_rad: self.x_s[2],
            attitude: self.pad_attitude,
        }
    }

    fn read_pad(&mut self) {
        if let Some(pad) = &self.pad {
            let t = Duration::from_secs_f64(self.t.max(0.0));
            self.pad_attitude = pad.with_emulator(|e| {
                e.advance_to(t);
                e.model().position_rad()
            });
        }
    }

    fn emit_poses(&mut self) {
        loop {
            let t = self.pose_clock.time_of(self.next_pose);
            if t > self.t + 1e-12 {
                break;
            }
            let stopped = self
                .faults
                .multirotor_poses_stop_at
                .is_some_and(|t0| t >= t0);
            if !stopped {
                self.poses.push_back(PoseSample {
                    t_secs: t,
                    body: self.bodies[0],
                    position_m: [self.x_m[0], self.x_m[1], self.x_m[2]],
                    orientation_wxyz: quaternion_from_rpy(self.x_m[6], self.x_m[7], 0.0),
                });
            }
            self.poses.push_back(PoseSample {
                t_secs: t,
                body: self.bodies[1],
                position_m: [self.x_s[0], self.x_s[1], 0.0],
                orientation_wxyz: quaternion_from_rpy(0.0, 0.0, self.x_s[2]),
            });
            self.next_pose += 1;
        }
        // A consumer that stops reading must not grow the queue without bound.
        while self.poses.len() > 4096 {
            self.poses.pop_front();
        }
    }

    /// Integrates up to world time `t` (no-op for a `t` in the past).
    pub fn advance_to(&mut self, t: f64) {
        let dt = self.config.sim_dt_secs;
        self.read_pad();
        self.emit_poses();
        while self.t + 0.5 * dt <= t {
            self.step(dt);
            self.t += dt;
            self.read_pad();
            self.emit_poses();
        }
    }

    fn step(&mut self, dt: f64) {
        let mc = &self.config.multirotor;
        let plane_before = self.plane();
        // The carrier (its base controller stops 0.5 s after the last command).
        if self.t - self.last_ground_t > 0.5 {
            self.u_s = [0.0; 2];
        }
        let mut sn = [0.0; 3];
        self.config
            .platform
            .model
            .step(&self.x_s, &self.u_s, dt, &mut sn);
        self.x_s = sn;
        if self.resting {
            return;
        }
        // The Crazyflie's commander: level 0.5 s after the last setpoint, motors off
        // after 2 s.
        let mut u = self.u_m;
        if let Some(t0) = self.last_setpoint_t {
            if self.t - t0 > 2.0 {
                u = [0.0; 3];
            } else if self.t - t0 > 0.5 {
                u[0] = 0.0;
                u[1] = 0.0;
            }
        }
        let mut xn = [0.0; MR_NX];
        mc.model.step(&self.x_m, &u, dt, &mut xn);
        if let Some((t0, t1, a)) = self.faults.gust
            && (t0..t1).contains(&self.t)
        {
            xn[3] += a[0] * dt;
            xn[4] += a[1] * dt;
        }
        self.x_m = xn;
        // Contact.
        let plane = self.plane();
        let feet = [self.x_m[0], self.x_m[1], self.x_m[2] - mc.feet_offset_m];
        let surface = plane.height_at(feet[0], feet[1]);
        let local = plane.to_pad_frame([feet[0], feet[1], surface]);
        let half = 0.5 * self.config.pad.side_m;
        let on_pad = local[0].abs() <= half && local[1].abs() <= half;
        let ground = if on_pad && feet[2] <= surface {
            Some((
                surface,
                (surface - plane_before.height_at(feet[0], feet[1])) / dt,
            ))
        } else if feet[2] <= 0.0 {
            Some((0.0, 0.0))
        } else {
            None
        };
        if let Some((z, surface_rate)) = ground {
            if self.contact.is_none() {
                self.contact = Some(Contact {
                    t_secs: self.t + dt,
                    point_m: [feet[0], feet[1], z],
                    on_pad: z > 0.0,
                    speed_m_s: surface_rate - self.x_m[5],
                    tilt_rad: TiltingPad::tilt_rad(self.pad_attitude),
                });
            }
            self.x_m = [
                feet[0],
                feet[1],
                z + mc.feet_offset_m,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            ];
            self.resting = true;
        }
    }

    fn set_input(&mut self, u: [f64; 3]) {
        self.u_m = u;
        // Enough thrust to lift off again ends the rest.
        if self.resting && u[2] > self.config.multirotor.model.gravity * 1.05 {
            self.resting = false;
        }
    }
}

/// The simulated Crazyflie's radio.
#[derive(Debug, Clone)]
pub struct SimCrazyflie(pub SharedWorld);

impl SimCrazyflie {
    fn radio(w: &World) -> Result<(), HwError> {
        match w.faults.radio_dead_from {
            Some(t0) if w.t >= t0 => Err(HwError::Link("simulated radio dropout".into())),
            _ => Ok(()),
        }
    }
}

impl CrazyflieLink for SimCrazyflie {
    fn send_rpyt(&mut self, s: &RpytSetpoint) -> Result<(), HwError> {
        let mut w = self.0.borrow_mut();
        Self::radio(&w)?;
        let t = w.t;
        w.last_setpoint_t = Some(t);
        w.log.setpoints.push((t, *s));
        let thrust = w.thrust.thrust_mps2(s.thrust);
        let u = [
            f64::from(s.roll_deg).to_radians(),
            f64::from(s.pitch_deg).to_radians(),
            thrust,
        ];
        w.set_input(u);
        Ok(())
    }

    fn stop_motors(&mut self) -> Result<(), HwError> {
        let mut w = self.0.borrow_mut();
        Self::radio(&w)?;
        let t = w.t;
        w.log.stops.push(t);
        w.set_input([0.0; 3]);
        Ok(())
    }

    fn battery_volts(&mut self) -> Result<Option<f64>, HwError> {
        Ok(Some(self.0.borrow().battery_volts))
    }
}

/// The simulated carrier's base controller.
#[derive(Debug, Clone)]
pub struct SimGround(pub SharedWorld);

impl GroundLink for SimGround {
    fn send_velocity(&mut self, v_mps: f64, omega_rad_s: f64) -> Result<(), HwError> {
        let mut w = self.0.borrow_mut();
        if w.faults.ground_dead_from.is_some_and(|t0| w.t >= t0) {
            return Err(HwError::Link("simulated base controller offline".into()));
        }
        let t = w.t;
        w.last_ground_t = t;
        w.log.ground.push((t, [v_mps, omega_rad_s]));
        w.u_s = [v_mps, omega_rad_s];
        Ok(())
    }
}

/// The simulated motion capture.
#[derive(Debug, Clone)]
pub struct SimPoses(pub SharedWorld);

impl PoseSource for SimPoses {
    fn next_pose(&mut self, _timeout: Duration) -> Result<Option<PoseSample>, HwError> {
        Ok(self.0.borrow_mut().poses.pop_front())
    }
}

/// The world's clock: sleeping integrates the world, at once (faster than real time) or
/// paced to the wall clock (a dry run to watch, or to interrupt with Ctrl-C).
#[derive(Debug, Clone)]
pub struct SimClock {
    /// The world.
    pub world: SharedWorld,
    /// Pace world time to the wall clock from this instant (world time 0).
    pub paced_from: Option<std::time::Instant>,
}

impl SimClock {
    /// A clock that runs as fast as the loop.
    #[must_use]
    pub fn new(world: SharedWorld) -> Self {
        Self {
            world,
            paced_from: None,
        }
    }
}

impl Clock for SimClock {
    fn now(&self) -> f64 {
        self.world.borrow().t
    }

    fn sleep_until(&mut self, t_secs: f64) {
        if let Some(t0) = self.paced_from
            && let Ok(due) = Duration::try_from_secs_f64(t_secs.max(0.0))
        {
            let wait = (t0 + due).saturating_duration_since(std::time::Instant::now());
            std::thread::sleep(wait);
        }
        self.world.borrow_mut().advance_to(t_secs);
    }
}
