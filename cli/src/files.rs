//! The size limit of every kind of file the command line reads, and its one reader
//! [`read_text`] ([`gp::read_text_bounded`]): a file is read to at most its limit plus one
//! byte and refused past it, so a stream such as `/dev/zero` or a wrong file of gigabytes
//! is an error naming the file and the limit, not a process that grows until it is
//! killed. Each limit is sized from the largest legitimate file of its kind with a wide
//! margin. The GP model file ([`gp::MAX_MODEL_FILE_BYTES`]), the instance file
//! ([`dmpc::instance::MAX_INSTANCE_FILE_BYTES`]) and the deck record
//! ([`dmpc::sea::record::MAX_BYTES`]) have theirs in the crates that read them.

use std::path::Path;

use anyhow::Result;

/// A trial or hardware configuration (TOML), and an experiment directory's copy of it:
/// 1 MB. Every key of a configuration written out in full (`run --print-config`) is
/// 3 kB, 3.7 kB with a `[sea]` table.
pub const CONFIG_BYTES: u64 = 1_000_000;

/// Recorded tilt samples for `train-gp --csv`: 64 MB, a million rows of up to 64 bytes
/// (a row `qx,qy,t_wave,tilt_deg` is about 30; `--subsample` fits 2000 of them).
pub const SAMPLES_CSV_BYTES: u64 = 64_000_000;

/// A motion-capture replay (`hw.pose.file`): 64 MB, an hour at 100 Hz of rows of up to
/// 170 bytes.
pub const POSE_REPLAY_BYTES: u64 = 64_000_000;

/// IPOPT's results (`peer --ipopt`): 64 MB. One instance's entry, its solution at horizon
/// 500 included, is under 0.2 MB.
pub const IPOPT_RESULTS_BYTES: u64 = 64_000_000;

/// A trial's result or an experiment record (JSON, written by this program): 16 MB; one
/// is a few kB.
pub const RESULT_BYTES: u64 = 16_000_000;

/// A zenoh password file: 64 kB (its first line is the password).
pub const PASSWORD_BYTES: u64 = 64_000;

/// Reads the text file at `path` of kind `what`, refusing more than `max_bytes`.
///
/// # Errors
/// The file cannot be read, holds more than `max_bytes` bytes, or is not UTF-8; the
/// message names the kind of file, the path and the cause.
pub fn read_text(path: &Path, max_bytes: u64, what: &'static str) -> Result<String> {
    Ok(gp::read_text_bounded(path, max_bytes, what)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_full_default_configuration_is_far_inside_its_limit() {
        let text = dmpc::TrialConfig::default().to_toml().unwrap();
        assert!((text.len() as u64) * 50 < CONFIG_BYTES, "{}", text.len());
    }

    #[test]
    fn a_stream_is_refused_naming_the_file_and_the_limit() {
        let e = read_text(Path::new("/dev/zero"), CONFIG_BYTES, "configuration").unwrap_err();
        assert_eq!(
            format!("{e:#}"),
            "the configuration /dev/zero is larger than the limit of 1.0 MB (1000000 bytes) for this kind of file; reading stopped there (is it the right file?)"
        );
    }
}
