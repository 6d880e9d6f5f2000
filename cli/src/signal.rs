//! SIGINT, SIGTERM and SIGHUP as one process-wide flag (the `ctrlc` crate with its
//! `termination` feature): the commands that move hardware (`run --hw`, `pad set`,
//! `pad wave`) poll it and leave the hardware safe before they exit, instead of dying
//! mid-command.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// The flag raised by SIGINT, SIGTERM or SIGHUP. The first call installs the handler
/// (once per process; later calls return the same flag). Once installed, these signals no
/// longer end the process: the caller must poll the flag.
pub fn interrupt_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = Arc::clone(&flag);
        if let Err(e) = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst)) {
            eprintln!(
                "warning: no SIGINT/SIGTERM handler ({e}); the hardware's own watchdogs are the only safety net"
            );
        }
        flag
    })
    .clone()
}

/// Whether `flag` was raised.
#[must_use]
pub fn raised(flag: &AtomicBool) -> bool {
    flag.load(Ordering::SeqCst)
}
