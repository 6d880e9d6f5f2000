//! The two agents of a trial, built on the tilt map its strategy asks for: the wave model
//! itself (the oracle), a GP (offline, or online from the prior's first points), or at sea
//! the map of [`super::sea_maps`].

use std::rc::Rc;

use super::error::SimError;
use super::sea_maps::sea_map;
use crate::agent::{MultirotorAgent, PlatformAgent};
use crate::config::TrialConfig;
use crate::sea::maps::LiveDeckMap;
use crate::tilt::{GpMap, TiltMap, WaveModel};

/// The tilt map the agents use for a trial.
#[derive(Debug, Clone)]
pub enum MapChoice {
    /// The oracle: the wave model itself.
    Oracle,
    /// A GP (online learning per the configuration).
    Gp(Box<gp::GaussianProcess>),
}

/// The GP the online map starts from: the prior's hyperparameters (learned beforehand)
/// conditioned on its first `n` training points only. The λ* and the goal box still come
/// from the prior, so the weights do not depend on how little the map knows yet.
///
/// # Errors
/// [`gp::GpError`] if the GP cannot be rebuilt.
pub fn online_start(
    prior: &gp::GaussianProcess,
    n: usize,
) -> Result<gp::GaussianProcess, gp::GpError> {
    let n = n.clamp(1, prior.len());
    let d = prior.input_dim();
    let data = gp::Dataset::from_flat(
        d,
        prior.inputs()[..n * d].to_vec(),
        prior.targets()[..n].to_vec(),
    )?;
    gp::GaussianProcess::builder(prior.kernel().clone(), data)
        .noise_variance(prior.noise_variance())
        .prior_mean(prior.prior_mean())
        .input_period(prior.input_period())
        .build()
}

/// The two agents of a trial, on the map of its strategy.
#[derive(Debug)]
pub struct Agents {
    /// The multirotor agent.
    pub multirotor: MultirotorAgent,
    /// The platform agent.
    pub platform: PlatformAgent,
    /// The GP map both use, when the strategy uses one (online learning updates it).
    pub gp_map: Option<Rc<GpMap>>,
    /// At sea, the map the world keeps up to date (the oracle's pose, the forecast's
    /// measurements).
    pub live_deck: Option<LiveDeckMap>,
}

/// Builds both agents of `config` on the map its strategy asks for: the oracle (the wave
/// model itself) or the GP of `map_choice` (online: started from the prior's first
/// points, with the prior setting the weights and the goal box). The simulator and the
/// hardware loop (`dmpc-cli run --hw`) both start here.
///
/// # Errors
/// A GP strategy without a GP, a GP that cannot be built, or a solver set-up error.
pub fn build_agents(config: &TrialConfig, map_choice: &MapChoice) -> Result<Agents, SimError> {
    let strategy = config.strategy;
    let wave: WaveModel = config.wave.model;
    // The map both agents use (and, online, the prior that sets the weights and the box).
    let mut gp_map: Option<Rc<GpMap>> = None;
    let mut weights_map: Option<Rc<dyn TiltMap>> = None;
    let mut data_box = None;
    let mut live = None;
    let mut heave_envelope_m = 0.0;
    let mut heading = None;
    let map: Rc<dyn TiltMap> = if let Some(sea) = &config.sea {
        let m = sea_map(config, sea)?;
        data_box = m.data_box;
        live = m.live;
        heave_envelope_m = m.heave_envelope_m;
        heading = m.heading;
        m.map
    } else if strategy.uses_predictor() {
        return Err(SimError::NeedsSea(strategy.name()));
    } else if strategy.uses_gp() {
        let MapChoice::Gp(gp) = map_choice else {
            return Err(SimError::MissingGp(strategy.name()));
        };
        let prior = GpMap::new(gp.as_ref().clone())?;
        data_box = Some(prior.data_box());
        let m = if config.gp.online {
            weights_map = Some(Rc::new(prior));
            Rc::new(GpMap::online(
                online_start(gp, config.gp.initial_samples)?,
                config.gp.window,
            )?)
        } else {
            Rc::new(prior)
        };
        gp_map = Some(Rc::clone(&m));
        m
    } else {
        Rc::new(wave)
    };

    let pc = &config.platform;
    let mc = &config.multirotor;
    let z_d = pc.deck_height_m;
    let arena = pc.arena_half_width_m();
    let side = config.pad.side_m;
    let mut multirotor =
        MultirotorAgent::new(mc, strategy, z_d, side, arena, Some(Rc::clone(&map))).map_err(
            |source| SimError::Solver {
                agent: "multirotor",
                source,
            },
        )?;
    multirotor.set_touchdown_limits(&config.touchdown, &config.pad);
    let platform = PlatformAgent::new(
        pc,
        strategy,
        mc.freshness_limits(),
        Some(Rc::clone(&map)),
        weights_map,
        data_box,
    )
    .map_err(|source| SimError::Solver {
        agent: "platform",
        source,
    })?;
    let mut platform = platform;
    if heave_envelope_m > 0.0 {
        // The multirotor's goal follows the heaving deck below its nominal height.
        platform.set_min_goal_altitude_m(z_d - heave_envelope_m);
    }
    // The platform's spatial job at sea: how the vessel lies to the waves.
    if let Some(h) = heading {
        let q_s = pc.usv.weights.q[0].max(pc.usv.weights.q[1]);
        let lambda_h = pc
            .lambda_h
            .unwrap_or_else(|| crate::strategy::lambda_h_star(&h, q_s, pc.mpc.horizon));
        if lambda_h > 0.0 {
            platform.set_heading_map(Rc::new(h), lambda_h);
        }
    }
    Ok(Agents {
        multirotor,
        platform,
        gp_map,
        live_deck: live,
    })
}
