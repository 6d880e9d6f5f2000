//! Byte transports under the pad driver: a real serial port, or anything a test injects
//! (an emulator in memory, a pseudo-terminal).

use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

use serialport::SerialPort;

use crate::error::HwError;

/// A byte link to the pad.
///
/// Contract: [`read`](Self::read) returns `Ok(0)` when nothing arrived within `timeout`
/// (a quiet line is not an error); an `Err` means the link itself failed, after which the
/// driver calls [`reconnect`](Self::reconnect) before using it again.
pub trait Transport {
    /// Writes all of `bytes`.
    ///
    /// # Errors
    /// The link failed.
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()>;

    /// Reads whatever arrives first, waiting at most `timeout`; `Ok(0)` if nothing did.
    ///
    /// # Errors
    /// The link failed.
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize>;

    /// Drops the link and opens it again.
    ///
    /// # Errors
    /// It could not be reopened (yet).
    fn reconnect(&mut self) -> io::Result<()>;

    /// Waits `duration` before the next reconnection attempt (a simulated link advances
    /// its own clock instead of sleeping).
    fn pause(&mut self, duration: Duration) {
        std::thread::sleep(duration);
    }

    /// The link's clock, which the driver's timeouts are measured on (a simulated link
    /// returns its simulated time, so timeouts are exact and instantaneous).
    fn now(&self) -> Instant {
        Instant::now()
    }
}

/// The pad's USB serial port (115200 8N1), reopened by path after it disappears (a USB
/// replug or a `/dev/serial/by-id/...` symlink that comes back).
#[derive(Debug)]
pub struct SerialTransport {
    path: String,
    baud: u32,
    port: Option<Box<dyn SerialPort>>,
}

impl SerialTransport {
    /// Opens `path` at [`PAD_BAUD`](crate::PAD_BAUD).
    ///
    /// # Errors
    /// [`HwError::Open`] if the port cannot be opened.
    pub fn open(path: &str) -> Result<Self, HwError> {
        let mut t = Self {
            path: path.to_owned(),
            baud: crate::PAD_BAUD,
            port: None,
        };
        t.port = Some(t.open_port().map_err(|source| HwError::Open {
            path: path.to_owned(),
            source,
        })?);
        Ok(t)
    }

    /// The device path.
    #[must_use]
    pub fn path(&self) -> &str {
        &self.path
    }

    fn open_port(&self) -> serialport::Result<Box<dyn SerialPort>> {
        let port = serialport::new(&self.path, self.baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(10))
            .open()?;
        // Bytes from before this connection answer requests we did not make.
        port.clear(serialport::ClearBuffer::Input)?;
        Ok(port)
    }

    fn port(&mut self) -> io::Result<&mut Box<dyn SerialPort>> {
        self.port
            .as_mut()
            .ok_or_else(|| io::Error::new(io::ErrorKind::NotConnected, "serial port not open"))
    }

    /// Marks the port dead when `result` is an error.
    fn check<T>(&mut self, result: io::Result<T>) -> io::Result<T> {
        if result.is_err() {
            self.port = None;
        }
        result
    }
}

impl Transport for SerialTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        let result = self.port().and_then(|p| {
            p.write_all(bytes)?;
            p.flush()
        });
        self.check(result)
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        let result = self.port().and_then(|p| {
            p.set_timeout(timeout.max(Duration::from_millis(1)))?;
            match p.read(buf) {
                Ok(0) => Err(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    "serial port closed",
                )),
                Err(e) if e.kind() == io::ErrorKind::TimedOut => Ok(0),
                other => other,
            }
        });
        self.check(result)
    }

    fn reconnect(&mut self) -> io::Result<()> {
        self.port = None;
        self.port = Some(self.open_port().map_err(io::Error::from)?);
        Ok(())
    }
}
