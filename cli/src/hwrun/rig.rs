//! The devices of a hardware trial and the loop's clock: [`RigParts`] names the five device
//! types of a rig once (the Crazyflie's link, the ground robot's link, the pose source,
//! the pad's transport, the clock), [`Devices`] holds one of each, and [`Rig`] spells a
//! rig by its five types. Every function of the loop is generic over one `R: RigParts`.

use std::time::{Duration, Instant};

use hw::crazyflie::{Crazyflie, CrazyflieLink};
use hw::ground::{GroundLink, GroundRobot};
use hw::pose::PoseSource;
use hw::{Pad, Transport};

/// The loop's clock: seconds since the run started.
pub trait Clock {
    /// Now, s.
    fn now(&self) -> f64;
    /// Returns at `t_secs` (at once if it has passed).
    fn sleep_until(&mut self, t_secs: f64);
}

/// The host's monotonic clock.
#[derive(Debug, Clone, Copy)]
pub struct WallClock {
    start: Instant,
}

impl Default for WallClock {
    fn default() -> Self {
        Self {
            start: Instant::now(),
        }
    }
}

impl Clock for WallClock {
    fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn sleep_until(&mut self, t_secs: f64) {
        let dt = t_secs - self.now();
        if dt > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(dt));
        }
    }
}

/// The device types of a rig, named once. Implemented for every 5-tuple
/// `(Crazyflie link, ground link, pose source, pad transport, clock)`, which is what
/// [`Rig`] passes to [`Devices`].
pub trait RigParts {
    /// The Crazyflie's radio link (or its simulation).
    type Crazyflie: CrazyflieLink;
    /// The ground robot's link.
    type Ground: GroundLink;
    /// Motion capture.
    type Poses: PoseSource;
    /// The pad's byte transport.
    type Transport: Transport;
    /// The loop's clock.
    type Clock: Clock;
}

impl<C: CrazyflieLink, G: GroundLink, P: PoseSource, T: Transport, K: Clock> RigParts
    for (C, G, P, T, K)
{
    type Crazyflie = C;
    type Ground = G;
    type Poses = P;
    type Transport = T;
    type Clock = K;
}

/// The devices of a hardware trial.
#[derive(Debug)]
pub struct Devices<R: RigParts> {
    /// The multirotor.
    pub crazyflie: Crazyflie<R::Crazyflie>,
    /// The carrier.
    pub ground: GroundRobot<R::Ground>,
    /// Motion capture.
    pub poses: R::Poses,
    /// The tilting pad (open; pre-flight pings it).
    pub pad: Pad<R::Transport>,
    /// The port the pad was opened on (for messages).
    pub pad_port: String,
    /// The clock.
    pub clock: R::Clock,
}

/// A rig by its five device types: `Rig<C, G, P, T, K>` is `Devices<(C, G, P, T, K)>`,
/// built with a struct expression `Rig { crazyflie, ground, poses, pad, pad_port, clock }`.
pub type Rig<C, G, P, T, K> = Devices<(C, G, P, T, K)>;
