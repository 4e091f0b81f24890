//! An Xsens MTi-10 on a pseudo-terminal, at the byte level: the serial path of mti-shm without
//! hardware (what it does and why: `docs/emulator.md`).
//!
//! - [`EmulatorOptions`] (its command line and a serde type) becomes the checked
//!   [`EmulatorConfig`] ([`config`]); [`run()`] runs the emulator until stopped and returns
//!   its [`EmulatorStats`].
//! - [`mti10::Mti10`]: the device's message handling without I/O, a sans-io state machine
//!   that tests drive directly; [`link::LinkModel`]: the UART and USB-serial converter;
//!   [`faults::Injector`]: line faults that a conforming decoder can account for exactly;
//!   [`pty::Pty`]: the pseudo-terminal; [`waker::Waker`]: waiting for due instants on time.
//! - [`SentFrame`]: one line of the sent-frames log (`--log-sent`), and [`EmulatorStats`] its
//!   summary (`--summary`): the typed files the tests and `mti-dev soak` read ([`sent`]).
//! - [`cmd`]: the `mti-emulator` binary's command line ([`cmd::Cli`]) and what it does.

pub mod cmd;
pub mod config;
pub mod faults;
pub mod link;
pub mod mti10;
pub mod pty;
pub mod run;
pub mod sent;
pub mod waker;

pub use config::{DriverNoise, EmulatorConfig, EmulatorOptions, OptionError};
pub use run::{DRAIN_TIMEOUT_NS, EmulatorError, EmulatorStats, SPLIT_GAP_NS, run};
pub use sent::{SentFrame, SentLogError, read_sent_log, read_summary, write_summary};
