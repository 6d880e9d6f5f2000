//! The pre-flight checks of a hardware trial ([`preflight`]), in order, each failing with
//! an error naming what failed:
//!
//! 1. the pad: PING answers with the protocol and a firmware version of at least
//!    `hw.min_pad_firmware`; NEUTRAL is acknowledged as level, (0, 0) cdeg;
//! 2. poses of both bodies arrive within `hw.preflight_pose_wait_secs`, each inside the
//!    geofence (multirotor in x, y, z; carrier in x, y);
//! 3. the Crazyflie: no emergency stop latched, the battery (when the link reports it) at
//!    least `hw.min_battery_volts`;
//! 4. the ground robot accepts a stop.

use hw::error::display_chain;

use super::config::{HwConfig, HwTrialConfig};
use super::poses::{BODY_NAMES, BodyEstimate, drain};
use super::report::{HwRunError, Preflight};
use super::rig::{Clock, Devices, RigParts};

/// The pre-flight checks (see the module's documentation).
///
/// # Errors
/// [`HwRunError`] naming the failed check.
pub fn preflight<R: RigParts>(
    config: &HwTrialConfig,
    rig: &mut Devices<R>,
) -> Result<Preflight, HwRunError> {
    checks(config, rig).map(|(p, _)| p)
}

/// The pre-flight checks, and the pose estimates they gathered (the loop starts from them).
pub(super) fn checks<R: RigParts>(
    config: &HwTrialConfig,
    rig: &mut Devices<R>,
) -> Result<(Preflight, [BodyEstimate; 2]), HwRunError> {
    let hw = &config.hw;
    let (pad_protocol, pad_firmware) = check_pad(hw, rig)?;
    let est = wait_for_poses(hw, rig)?;
    let battery_volts = check_crazyflie(hw, rig)?;
    rig.ground.stop().map_err(HwRunError::Ground)?;
    let report = Preflight {
        pad_port: rig.pad_port.clone(),
        pad_protocol,
        pad_firmware,
        battery_volts,
        multirotor_m: est[0].position(),
        platform_m: est[1].position(),
    };
    Ok((report, est))
}

/// The pad: PING (protocol, firmware `major.minor` at least `hw.min_pad_firmware`), then
/// NEUTRAL acknowledged level.
fn check_pad<R: RigParts>(hw: &HwConfig, rig: &mut Devices<R>) -> Result<(u8, String), HwRunError> {
    let port = rig.pad_port.clone();
    let pong = rig.pad.ping().map_err(|source| HwRunError::PadLink {
        port: port.clone(),
        source,
    })?;
    let [major, minor] = pong.firmware.to_be_bytes();
    if [major, minor] < hw.min_pad_firmware {
        return Err(HwRunError::PadCheck {
            port,
            reason: format!(
                "firmware {major}.{minor} is older than the required {}.{} (hw.min_pad_firmware)",
                hw.min_pad_firmware[0], hw.min_pad_firmware[1]
            ),
        });
    }
    let level = rig.pad.neutral().map_err(|source| HwRunError::PadLink {
        port: port.clone(),
        source,
    })?;
    if (level.pitch_cdeg, level.roll_cdeg) != (0, 0) {
        return Err(HwRunError::PadCheck {
            port,
            reason: format!(
                "NEUTRAL acknowledged ({}, {}) cdeg instead of level",
                level.pitch_cdeg, level.roll_cdeg
            ),
        });
    }
    Ok((pong.protocol, format!("{major}.{minor}")))
}

/// Poses of both bodies within `hw.preflight_pose_wait_secs` (polled every 5 ms), each
/// inside the geofence.
fn wait_for_poses<R: RigParts>(
    hw: &HwConfig,
    rig: &mut Devices<R>,
) -> Result<[BodyEstimate; 2], HwRunError> {
    let bodies = [hw.pose.multirotor_body, hw.pose.platform_body];
    let mut est = [BodyEstimate::default(); 2];
    let t0 = rig.clock.now();
    loop {
        let now = rig.clock.now();
        drain(
            &mut rig.poses,
            bodies,
            &mut est,
            now,
            hw.pose.velocity_filter_secs,
        )
        .map_err(HwRunError::PoseSource)?;
        if est.iter().all(|e| e.last.is_some()) {
            break;
        }
        if now - t0 >= hw.preflight_pose_wait_secs {
            let i = est.iter().position(|e| e.last.is_none()).unwrap_or(0);
            return Err(HwRunError::NoPose {
                body: BODY_NAMES[i],
                id: bodies[i],
                wait_secs: hw.preflight_pose_wait_secs,
            });
        }
        rig.clock.sleep_until(now + 0.005);
    }
    for (i, e) in est.iter().enumerate() {
        if let Some((axis, value, range)) = hw.geofence.violation(e.position(), i == 0) {
            return Err(HwRunError::OutsideGeofence {
                body: BODY_NAMES[i],
                axis,
                value,
                range,
            });
        }
    }
    Ok(est)
}

/// The Crazyflie: no emergency stop latched; its battery (if reported), V, at least
/// `hw.min_battery_volts`.
fn check_crazyflie<R: RigParts>(
    hw: &HwConfig,
    rig: &mut Devices<R>,
) -> Result<Option<f64>, HwRunError> {
    if rig.crazyflie.state() == hw::crazyflie::ArmState::EmergencyStopped {
        return Err(HwRunError::Crazyflie(
            "an emergency stop is latched; reset it first".into(),
        ));
    }
    let battery = rig
        .crazyflie
        .battery_volts()
        .map_err(|e| HwRunError::Crazyflie(format!("link down: {}", display_chain(&e))))?;
    if let Some(v) = battery
        && v < hw.min_battery_volts
    {
        return Err(HwRunError::Crazyflie(format!(
            "battery {v:.2} V is below {:.2} V (hw.min_battery_volts)",
            hw.min_battery_volts
        )));
    }
    Ok(battery)
}
