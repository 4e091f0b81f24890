//! The real MTi-10 over a serial port: opening and probing the port ([`port`]), the
//! configuration handshake ([`control`]), and the output configuration built from `[driver]`
//! ([`output`], the codec's `mti_xbus::output`, shared with the emulator).

pub mod control;
pub mod doctor;
pub mod handshake;
/// The output configuration and its wire arithmetic: the crate `mti-xbus`'s module (here so
/// that `mti_driver::device::output::…` paths stay).
pub use mti_xbus::output;
pub mod port;

pub use control::{Connection, DeviceIdentity, DeviceInfo, SetupRequest};

use crate::xbus::{DeviceId, ErrorCode, MessageError};
use thiserror::Error;

/// What can go wrong talking to the device.
#[derive(Debug, Error)]
pub enum DeviceError {
    /// The serial port could not be opened or configured.
    #[error("serial port {port}: {source}{hint}", hint = serial_hint(source))]
    Serial {
        /// The port path.
        port: String,
        /// What serialport said.
        source: serialport::Error,
    },
    /// Reading or writing the port failed (unplugged, hung up).
    #[error("serial port {port}: {what}: {source}")]
    Io {
        /// The port path.
        port: String,
        /// What was being done.
        what: &'static str,
        /// The I/O error.
        source: std::io::Error,
    },
    /// `auto` found no Xsens USB device.
    #[error(
        "no Xsens USB device (vendor 0x2639) found among the serial ports; give --port PATH \
         (`mti-driver list-ports` lists them)"
    )]
    NoXsensPort,
    /// Listing the serial ports failed.
    #[error("listing serial ports: {0}")]
    List(serialport::Error),
    /// No answer at any probed baud rate.
    #[error(
        "no Xsens device answered on {port} at {tried} Bd: check the cable, the port, and that \
         no other program holds it"
    )]
    NoAnswer {
        /// The port path.
        port: String,
        /// The baud rates tried, comma-separated.
        tried: String,
    },
    /// The device did not answer a request in time.
    #[error("the device on {port} did not answer {request} within {timeout_ms} ms")]
    Timeout {
        /// The port path.
        port: String,
        /// The request.
        request: &'static str,
        /// How long we waited, ms.
        timeout_ms: u64,
    },
    /// The device ignored GoToConfig and did not come back from a Reset.
    #[error(
        "the device on {port} ignored GoToConfig {tries} times and did not wake up after Reset"
    )]
    NoConfigState {
        /// The port path.
        port: String,
        /// GoToConfig attempts.
        tries: u32,
    },
    /// The device answered with an Error message.
    #[error("the device answered {request} with {code}{detail}")]
    Device {
        /// The request that failed.
        request: &'static str,
        /// The device's error code (its Display says what to do).
        code: ErrorCode,
        /// Extra facts, e.g. the bandwidth arithmetic for code 41 (starts with `; ` if set).
        detail: String,
    },
    /// A baud rate the device cannot use.
    #[error("baud rate {0} Bd is not one of the device's rates (9600 … 4000000)")]
    UnsupportedBaud(u32),
    /// A message could not be encoded (a bug, or an impossible configuration).
    #[error("encoding a message: {0}")]
    Encode(#[from] MessageError),
    /// The device on the port is not the one asked for (`--device-id`).
    #[error("the device on {port} is {found}, not {wanted}")]
    OtherDevice {
        /// The port path.
        port: String,
        /// The device id that answered.
        found: DeviceId,
        /// The device id asked for.
        wanted: DeviceId,
    },
    /// None of the candidate ports has the device asked for.
    #[error("no port of {candidates} has device {wanted}: {found}")]
    DeviceNotFound {
        /// The device id asked for.
        wanted: DeviceId,
        /// The ports tried, comma-separated.
        candidates: String,
        /// What each port had (device ids or errors), `; `-separated.
        found: String,
    },
    /// The configuration asks for no outputs.
    #[error("the output configuration is empty: list at least one of driver.outputs")]
    NoOutputs,
}

impl DeviceError {
    /// True for errors that a reopen may cure (port gone, device silent), false for those that
    /// need the user (device errors, bad configuration).
    pub fn is_transient(&self) -> bool {
        matches!(
            self,
            DeviceError::Serial { .. }
                | DeviceError::Io { .. }
                | DeviceError::NoXsensPort
                | DeviceError::NoAnswer { .. }
                | DeviceError::Timeout { .. }
                | DeviceError::NoConfigState { .. }
                | DeviceError::OtherDevice { .. }
                | DeviceError::DeviceNotFound { .. }
        )
    }
}

/// What to do about a port that would not open, for the errors a user can fix.
fn serial_hint(e: &serialport::Error) -> &'static str {
    match e.kind() {
        serialport::ErrorKind::Io(std::io::ErrorKind::PermissionDenied) => {
            "; you may not open it: add yourself to its group (usually `dialout`: sudo usermod \
             -aG dialout $USER, then log out and in) or install packaging/udev/99-mti-shm.rules; \
             `mti doctor` checks the set-up"
        }
        serialport::ErrorKind::NoDevice => {
            "; another program holds the port (another mti-driver, ModemManager for ~20 s after \
             plug-in, a terminal): `fuser PORT` names it; `mti doctor` checks the set-up"
        }
        serialport::ErrorKind::Io(std::io::ErrorKind::NotFound) => {
            "; no such port: `mti-driver list-ports` lists them, `mti doctor` checks the set-up"
        }
        _ => "",
    }
}
