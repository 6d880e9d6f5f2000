//! The trial's random streams, drawn from its seed in a fixed order (MODEL.md §8): the
//! wave clock's offset `t_0 ~ U[0, T_wave)` (or the configured fixed offset), then the
//! seeds of the sensor noise, the two links, the realism model and the sea.

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

use crate::channel::{AgentKind, SimChannel};
use crate::config::TrialConfig;
use crate::tilt::TiltMap;

/// The trial's wave-clock offset, s: drawn uniformly over one period from the seed
/// (the first draw of the trial's seed stream, MODEL.md §8) or the configured fixed offset.
#[must_use]
pub fn wave_offset_secs(config: &TrialConfig) -> f64 {
    draw_wave_offset(config, &mut ChaCha8Rng::seed_from_u64(config.seed))
}

fn draw_wave_offset(config: &TrialConfig, seeds: &mut ChaCha8Rng) -> f64 {
    if config.wave.random_phase {
        seeds.random::<f64>() * config.wave.model.period_secs()
    } else {
        config.wave.phase_offset_secs
    }
}

/// The trial's random streams, drawn from its seed in a fixed order (MODEL.md §8): the wave
/// clock's offset, then the seeds of the sensor noise and of the two links.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialSeeds {
    /// Offset of the wave clock, s.
    pub wave_offset_secs: f64,
    /// Seed of the sensor noise (poses, the pad's own tilt measurement).
    pub noise: u64,
    /// Seed of the multirotor → platform link.
    pub to_platform: u64,
    /// Seed of the platform → multirotor link.
    pub to_multirotor: u64,
    /// Seed of the realism model's effects (drawn after the links, so they are as before
    /// it).
    pub realism: u64,
    /// Seed of the sea's realisation (`[sea]`; drawn last, so the others are as before it).
    pub sea: u64,
}

impl TrialSeeds {
    /// The streams of `config.seed`.
    #[must_use]
    pub fn of(config: &TrialConfig) -> Self {
        let mut seeds = ChaCha8Rng::seed_from_u64(config.seed);
        let wave_offset_secs = draw_wave_offset(config, &mut seeds);
        let noise = seeds.random::<u64>();
        let to_platform = seeds.random::<u64>();
        let to_multirotor = seeds.random::<u64>();
        let realism = seeds.random::<u64>();
        let sea = seeds.random::<u64>();
        Self {
            wave_offset_secs,
            noise,
            to_platform,
            to_multirotor,
            realism,
            sea,
        }
    }

    /// The link into `receiver` (the simulator's channel model, seeded).
    #[must_use]
    pub fn channel_to(&self, config: &TrialConfig, receiver: AgentKind) -> SimChannel {
        let seed = match receiver {
            AgentKind::Platform => self.to_platform,
            AgentKind::Multirotor => self.to_multirotor,
        };
        SimChannel::new(config.channel.clone(), seed)
    }
}
