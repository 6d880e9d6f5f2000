//! Rerun recordings of a trial (`--rrd FILE`, `--spawn`, `--connect ADDR`), behind the
//! `rerun` cargo feature.

use std::path::Path;

use anyhow::Result;
use dmpc::TrialResult;
use dmpc::sim::TrialObserver;

/// A recording in progress.
pub trait Recorder {
    /// The observer the trial reports to.
    fn as_observer(&mut self) -> &mut dyn TrialObserver;
    /// Logs the result and flushes.
    ///
    /// # Errors
    /// A failed write.
    fn finish(&mut self, result: &TrialResult) -> Result<()>;
}

/// Opens a recording to a file, a spawned viewer, or a viewer at an address.
///
/// # Errors
/// In a build without the `rerun` feature, always.
#[cfg(not(feature = "rerun"))]
pub fn open(rrd: Option<&Path>, spawn: bool, connect: Option<&str>) -> Result<Box<dyn Recorder>> {
    let _ = (rrd, spawn, connect);
    anyhow::bail!("this build has no rerun support: rebuild dmpc-cli with `--features rerun`")
}
