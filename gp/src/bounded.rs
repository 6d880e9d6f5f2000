//! Reading a file with a size limit: every reader of the workspace goes through
//! [`read_bounded`] or [`read_text_bounded`], so a file that never ends (`/dev/zero`, a
//! FIFO, a growing log) or a file far larger than any legitimate one of its kind is refused
//! after at most `max_bytes + 1` bytes, before anything parses it. The limit is checked on
//! the bytes actually read, not on the file's metadata, which for a device or a pipe says
//! nothing.
//!
//! This module lives in the GP crate because it is the lowest crate every reader reaches:
//! the GP model file is read here, and `dmpc`, `hw` and the command line depend on it.

use std::io::Read;
use std::path::Path;

/// Why a bounded read failed. The message names the kind of file, the path and the cause
/// (the OS's words appear once: the I/O error is part of the message, not a source).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("cannot read the {what} {path}: {error}")]
    Io {
        /// What the file is (`GP model file`, `configuration`, ...).
        what: &'static str,
        /// The path.
        path: String,
        /// The OS's error.
        error: std::io::Error,
    },
    /// The file holds more than the limit of its kind.
    #[error(
        "the {what} {path} is larger than the limit of {} ({max_bytes} bytes) for this kind of file; reading stopped there (is it the right file?)",
        human_bytes(u128::from(*max_bytes))
    )]
    TooLarge {
        /// What the file is.
        what: &'static str,
        /// The path.
        path: String,
        /// The limit, bytes.
        max_bytes: u64,
    },
    /// The file is not UTF-8 text.
    #[error("the {what} {path} is not UTF-8 text (byte {offset} is not)")]
    NotText {
        /// What the file is.
        what: &'static str,
        /// The path.
        path: String,
        /// Offset of the first byte that is not valid UTF-8.
        offset: usize,
    },
}

/// `bytes` in B, kB, MB, GB, TB or PB (powers of 1000, one decimal).
pub(crate) fn human_bytes(bytes: u128) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < units.len() {
        v /= 1000.0;
        u += 1;
    }
    format!("{v:.1} {}", units[u])
}

/// Reads at most `max_bytes` bytes of the file at `path`: reads up to `max_bytes + 1`
/// and refuses the file if that many arrived, so an endless stream costs at most
/// `max_bytes + 1` bytes of memory.
///
/// ```
/// # use dmpc_gp::{ReadError, read_bounded};
/// let e = read_bounded("/dev/zero", 1000, "test file").unwrap_err();
/// assert!(matches!(e, ReadError::TooLarge { max_bytes: 1000, .. }));
/// assert_eq!(
///     e.to_string(),
///     "the test file /dev/zero is larger than the limit of 1.0 kB (1000 bytes) for this kind of file; reading stopped there (is it the right file?)"
/// );
/// ```
///
/// # Errors
/// [`ReadError::Io`] if the file cannot be opened or read, [`ReadError::TooLarge`] if it
/// holds more than `max_bytes` bytes.
pub fn read_bounded(
    path: impl AsRef<Path>,
    max_bytes: u64,
    what: &'static str,
) -> Result<Vec<u8>, ReadError> {
    let path = path.as_ref();
    let io = |error| ReadError::Io {
        what,
        path: path.display().to_string(),
        error,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > max_bytes {
        return Err(ReadError::TooLarge {
            what,
            path: path.display().to_string(),
            max_bytes,
        });
    }
    Ok(bytes)
}

/// [`read_bounded`], then the bytes as UTF-8 text.
///
/// ```
/// # use dmpc_gp::read_text_bounded;
/// let dir = std::env::temp_dir().join(format!("gp-bounded-doc-{}", std::process::id()));
/// std::fs::write(&dir, "x = 1\n").unwrap();
/// assert_eq!(read_text_bounded(&dir, 6, "test file").unwrap(), "x = 1\n");
/// assert!(read_text_bounded(&dir, 5, "test file").is_err());
/// std::fs::remove_file(&dir).unwrap();
/// ```
///
/// # Errors
/// As [`read_bounded`], and [`ReadError::NotText`] naming the first invalid byte.
pub fn read_text_bounded(
    path: impl AsRef<Path>,
    max_bytes: u64,
    what: &'static str,
) -> Result<String, ReadError> {
    let path = path.as_ref();
    let bytes = read_bounded(path, max_bytes, what)?;
    String::from_utf8(bytes).map_err(|e| ReadError::NotText {
        what,
        path: path.display().to_string(),
        offset: e.utf8_error().valid_up_to(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str, contents: &[u8]) -> std::path::PathBuf {
        let path = std::env::temp_dir().join(format!("gp-bounded-{}-{name}", std::process::id()));
        std::fs::write(&path, contents).unwrap();
        path
    }

    #[test]
    fn a_file_at_the_limit_is_read_and_one_byte_more_is_refused() {
        let path = temp("limit", &[b'a'; 100]);
        assert_eq!(read_bounded(&path, 100, "test file").unwrap().len(), 100);
        let e = read_bounded(&path, 99, "test file").unwrap_err();
        assert!(
            matches!(e, ReadError::TooLarge { max_bytes: 99, .. }),
            "{e}"
        );
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn an_endless_stream_is_refused_after_the_limit() {
        let e = read_bounded("/dev/zero", 4096, "GP model file").unwrap_err();
        assert_eq!(
            e.to_string(),
            "the GP model file /dev/zero is larger than the limit of 4.1 kB (4096 bytes) for this kind of file; reading stopped there (is it the right file?)"
        );
    }

    #[test]
    fn the_os_error_is_printed_once_and_names_the_file() {
        let e = read_bounded("/nonexistent/model.json", 10, "GP model file").unwrap_err();
        assert_eq!(
            e.to_string(),
            "cannot read the GP model file /nonexistent/model.json: No such file or directory (os error 2)"
        );
        assert!(std::error::Error::source(&e).is_none());
    }

    #[test]
    fn bytes_that_are_not_utf8_are_named_by_offset() {
        let path = temp("utf8", b"ab\xffcd");
        let e = read_text_bounded(&path, 10, "configuration").unwrap_err();
        assert!(matches!(e, ReadError::NotText { offset: 2, .. }), "{e}");
        std::fs::remove_file(path).unwrap();
    }
}
