//! Vehicle models (MODEL.md §2), each a continuous-time `ẋ = f(x, u)` written once for
//! every scalar type, with its RK4 step.

pub mod carrier;
pub mod double_integrator;
pub mod multirotor;
pub mod pad;
pub mod servo_pad;
pub mod unicycle;
pub mod usv;

pub use carrier::Carrier;
pub use double_integrator::DoubleIntegrator;
pub use multirotor::Multirotor;
pub use pad::{PadPlane, TiltingPad};
pub use servo_pad::ServoPad;
pub use unicycle::Unicycle;
pub use usv::Usv;

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.81;
