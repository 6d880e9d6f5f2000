//! The deck a trial at sea meets, as the strategy's map sees it: the deck oracle, the
//! paper's periodic GP learned from the deck's history, or the deck-motion predictor
//! started from it; the check that a deck record covers every instant the trial reads;
//! and the deck record of a finished trial.

use std::rc::Rc;

use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

use super::error::SimError;
use super::observer::{SAMPLE_RATE_HZ, Sample};
use super::seeds::TrialSeeds;
use crate::channel::standard_normal;
use crate::config::{CarrierKind, TrialConfig};
use crate::sea::deck::RaoCache;
use crate::sea::heading::{HEADING_MAP_ORDER, HeadingMap};
use crate::sea::maps::{DeckForecastMap, DeckOracle, LiveDeckMap};
use crate::sea::{Deck, SeaConfig, VesselPose};
use crate::tilt::{GpMap, TiltMap};

/// The deck motion a trial at sea met, as a deck record (`time_s, roll, pitch, heave`):
/// what the moving vessel's deck did at the pad, to play on the real pad
/// (`pad wave --record FILE --from H`) or to replay in simulation (`[sea] record = FILE`,
/// `record_start_secs = H`, with `wave.random_phase = false` and no phase offset, so the
/// record's clock is the trial's).
///
/// Its rows are the `H = sea.history_secs` before the trial, the vessel at rest at its
/// start as the learned maps saw it, every `1/SAMPLE_RATE_HZ` s (the trace's own rate),
/// and then the trace's samples (the pad's `[α, β]` is the deck's `[pitch, roll]`, and its
/// heave); the time column is 0 at the history's start, so the trial starts `H` s into
/// it. Between rows a replay interpolates linearly. `None` off the sea.
///
/// # Errors
/// [`SimError::Sea`] if the deck cannot be built or the rows do not make a record (too
/// many, or a sample that is not finite).
pub fn deck_record_of_trial(
    config: &TrialConfig,
    samples: &[Sample],
) -> Result<Option<crate::sea::DeckRecord>, SimError> {
    let Some(sea) = &config.sea else {
        return Ok(None);
    };
    let seeds = TrialSeeds::of(config);
    let deck = Deck::build(sea, seeds.sea)?;
    let at_start = VesselPose::at_rest(config.platform.start);
    let h = sea.history_secs;
    let dt = 1.0 / SAMPLE_RATE_HZ;
    let rows_before = (h / dt).round() as usize;
    let rows = rows_before + samples.len();
    if rows > crate::sea::record::MAX_ROWS {
        return Err(crate::sea::SeaError::Invalid(format!(
            "deck record of the trial: {rows} rows, more than {}",
            crate::sea::record::MAX_ROWS
        ))
        .into());
    }
    let mut cols: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(rows));
    let mut push = |t: f64, roll: f64, pitch: f64, heave: f64| {
        // The trace's last sample may repeat the time of the one before it.
        if cols[0].last().is_none_or(|&last| t > last) {
            for (c, v) in cols.iter_mut().zip([t, roll, pitch, heave]) {
                c.push(v);
            }
        }
    };
    let mut cache = RaoCache::default();
    let t0_wave = seeds.wave_offset_secs;
    for k in 0..rows_before {
        let t = k as f64 * dt;
        let m = deck.motion_cached(&mut cache, &at_start, t0_wave - h + t);
        push(t, m.roll_rad, m.pitch_rad, m.heave_m);
    }
    for s in samples {
        push(h + s.t_secs, s.pad[1], s.pad[0], s.deck_heave_m);
    }
    let [t, roll, pitch, heave] = cols;
    Ok(Some(crate::sea::DeckRecord::new(t, roll, pitch, heave)?))
}

/// The map of a trial at sea and what keeps it live.
pub(super) struct SeaMap {
    pub(super) map: Rc<dyn TiltMap>,
    pub(super) live: Option<LiveDeckMap>,
    pub(super) data_box: Option<([f64; 2], [f64; 2])>,
    /// The deck's heave envelope at the start ([`Deck::heave_envelope_m`]), m.
    pub(super) heave_envelope_m: f64,
    /// The deck's quiescence against the heading at the start, where the platform uses it
    /// (on the vessel, for a strategy whose platform uses a map and not the paper's GP;
    /// never for a record).
    pub(super) heading: Option<HeadingMap>,
}

/// The sea's map for the strategy at sea: the deck oracle (`uav-tilt`, `usv-tilt`,
/// `proposed`, and the unused map of `cooperative`), the paper's periodic GP learned from
/// the deck's tilt over the `history_secs` before the trial (`gp-mean`, `gp-mean-var`), or
/// the deck-motion predictor started from that history (`predictor`). All see the deck
/// the world plays (the same seed); the learned two only through noisy measurements.
pub(super) fn sea_map(config: &TrialConfig, sea: &SeaConfig) -> Result<SeaMap, SimError> {
    let seeds = TrialSeeds::of(config);
    let deck = Deck::build(sea, seeds.sea)?;
    let x0 = config.platform.start;
    let at_start = VesselPose::at_rest(x0);
    let heave_envelope_m = deck.heave_envelope_m(&at_start);
    let strategy = config.strategy;
    // The platform's spatial job at sea, on the vessel, for the strategies whose platform
    // uses a map (the paper's GP strategies keep the paper's map alone).
    let heading = if config.platform.carrier == CarrierKind::Usv
        && strategy.platform_uses_map()
        && !strategy.uses_gp()
    {
        HeadingMap::fit(
            &deck,
            at_start.position_m,
            sea.heave_rate_weight,
            HEADING_MAP_ORDER,
        )?
    } else {
        None
    };
    let t0_wave = seeds.wave_offset_secs;
    let period = sea.state.peak_period_secs;
    let noise_deg = config.sensing.tilt_noise_deg;
    if strategy.uses_gp() {
        let plan = crate::learn::SamplingPlan::default();
        let data = crate::sea::maps::sample_deck(
            &deck,
            plan.n,
            plan.q_lo,
            plan.q_hi,
            x0[2],
            [t0_wave - sea.history_secs, t0_wave],
            noise_deg,
            seeds.sea ^ 0x0067_7000,
        )?;
        let fit = crate::learn::fit_tilt_gp(data, period, 2, seeds.sea, &mut |_| {})?;
        let map = GpMap::new(fit.gp)?;
        let data_box = Some(map.data_box());
        return Ok(SeaMap {
            map: Rc::new(map),
            live: None,
            data_box,
            heave_envelope_m,
            heading,
        });
    }
    if strategy.uses_predictor() {
        let forecast = Rc::new(DeckForecastMap::new(
            &sea.predictor,
            sea.heave_rate_weight,
            period,
        )?);
        let mut rng = ChaCha8Rng::seed_from_u64(seeds.sea ^ 0x0f0e_ca57);
        let dt = sea.predictor.dt_secs();
        let n = (sea.predictor.window_secs / dt).ceil() as usize + 1;
        let angle_sd = noise_deg.to_radians();
        let mut rao_cache = RaoCache::default();
        for j in (1..=n).rev() {
            let t = t0_wave - dt * j as f64;
            let m = deck.motion_cached(&mut rao_cache, &at_start, t);
            forecast.observe(
                t,
                [
                    m.roll_rad + angle_sd * standard_normal(&mut rng),
                    m.pitch_rad + angle_sd * standard_normal(&mut rng),
                    m.heave_m + sea.heave_noise_m * standard_normal(&mut rng),
                    m.heave_rate_m_s + sea.heave_rate_noise_m_s * standard_normal(&mut rng),
                ],
            );
        }
        return Ok(SeaMap {
            map: Rc::clone(&forecast) as Rc<dyn TiltMap>,
            live: Some(LiveDeckMap::Forecast(forecast)),
            data_box: None,
            heave_envelope_m,
            heading,
        });
    }
    let oracle = Rc::new(DeckOracle::new(
        deck,
        at_start,
        sea.heave_rate_weight,
        period,
    ));
    Ok(SeaMap {
        map: Rc::clone(&oracle) as Rc<dyn TiltMap>,
        live: Some(LiveDeckMap::Oracle(oracle)),
        data_box: None,
        heave_envelope_m,
        heading,
    })
}

/// How long before the trial's start the strategy's map reads the deck, s: the paper's
/// periodic GP learns from the `sea.history_secs` before it, the predictor starts from
/// `⌈W/Δ⌉ + 1` samples `Δ` apart (its window `W`), the other maps read none.
fn history_read_secs(config: &TrialConfig, sea: &SeaConfig) -> f64 {
    if config.strategy.uses_gp() {
        sea.history_secs
    } else if config.strategy.uses_predictor() {
        let dt = sea.predictor.dt_secs();
        dt * ((sea.predictor.window_secs / dt).ceil() + 1.0)
    } else {
        0.0
    }
}

/// A deck record must hold every instant the trial reads: record time (from its first
/// row) `s + o − H` to `s + o + T`, with `s = sea.record_start_secs`, `o` the wave clock's
/// offset, `H` the history the strategy's map reads ([`history_read_secs`]) and `T =
/// time_limit_secs`. A record that ran out would hold its end row for the rest of the
/// trial (a still deck nobody recorded), so a short record is refused before the trial
/// starts, with the numbers that would make it fit.
///
/// # Errors
/// [`crate::sea::SeaError::Invalid`] naming `sea.record` and the window.
pub(super) fn check_record_covers(
    config: &TrialConfig,
    sea: &SeaConfig,
    deck: &Deck,
    offset_secs: f64,
) -> Result<(), crate::sea::SeaError> {
    let Deck::Record { record, .. } = deck else {
        return Ok(());
    };
    let [first, last] = record.span_secs();
    let length = last - first;
    let path = sea
        .record
        .as_ref()
        .map_or_else(String::new, |p| format!(" {}", p.display()));
    let s = sea.record_start_secs;
    let t = config.time_limit_secs;
    let begin = s + offset_secs;
    let history = history_read_secs(config, sea);
    // A thousandth of the simulator's step: the sum's rounding, not a real shortfall.
    let tol = 1e-3 * config.sim_dt_secs;
    if begin >= length {
        return Err(crate::sea::SeaError::Invalid(format!(
            "sea.record{path}: the trial starts {begin:.3} s after its first row (sea.record_start_secs {s} + the wave clock's offset {offset_secs:.3} s), at or after its end: the record is {length:.3} s long ({} rows)",
            record.len()
        )));
    }
    if begin - history < -tol {
        return Err(crate::sea::SeaError::Invalid(format!(
            "sea.record{path}: strategy {} reads the {history:.3} s of deck before the trial, but the trial starts {begin:.3} s after the record's first row (sea.record_start_secs {s} + the wave clock's offset {offset_secs:.3} s): set sea.record_start_secs to at least {:.3}",
            config.strategy,
            history - offset_secs
        )));
    }
    if begin + t > length + tol {
        return Err(crate::sea::SeaError::Invalid(format!(
            "sea.record{path}: the record is {length:.3} s long ({} rows), but the trial plays it from {begin:.3} s (sea.record_start_secs {s} + the wave clock's offset {offset_secs:.3} s) for time_limit_secs {t} s, to {:.3} s: it would hold its last row for the trial's last {:.3} s. Set time_limit_secs to at most {:.3}, or give a longer record",
            record.len(),
            begin + t,
            begin + t - length,
            length - begin
        )));
    }
    Ok(())
}
