//! The host side of the configuration handshake as a state machine without I/O
//! ([`Handshake`]), like the emulator's device side: it is fed the messages the device sent
//! and the time, and says what to send, when to change the port's baud rate and when it is
//! done. [`Connection`](super::Connection) runs it on a serial port; a test runs it against
//! the emulator's device state machine on a simulated line and clock.
//!
//! The sequence: answer a power-up WakeUp; find the baud rate (the port's first, then the
//! requested one, then [`PROBE_BAUDS`]) by sending GoToConfig, [`CONFIG_TRIES`] times per
//! rate while the device is heard; a device that is heard streaming but ignores GoToConfig
//! is Reset and set up after its WakeUp; then ReqDID, ReqProductCode, ReqFWRev; for a setup
//! the output configuration, a baud-rate change (SetBaudrate, Reset, WakeUp at the new rate)
//! and GoToMeasurement; for an identification GoToMeasurement only. A WakeUp is answered with
//! WakeUpAck at any time; an Error from the device ends the handshake with that error.

use super::output;
use super::{DeviceError, DeviceIdentity, DeviceInfo, SetupRequest};
use crate::xbus::{BaudCode, DeviceId, ErrorCode, FirmwareRev, Message, OutputSetting};

/// The baud rates probed after the port's and the requested one, in order, Bd.
pub use super::port::PROBE_BAUDS;

/// How long one GoToConfig waits for its ack, ns.
pub const CONFIG_ACK_TIMEOUT_NS: u64 = 300_000_000;
/// GoToConfig attempts before the Reset fallback.
pub const CONFIG_TRIES: u32 = 3;
/// How long a request waits for its reply, ns.
pub const REPLY_TIMEOUT_NS: u64 = 500_000_000;
/// How long to wait for the WakeUp after a Reset, ns.
pub const WAKE_UP_TIMEOUT_NS: u64 = 3_000_000_000;
/// How long to wait for a power-up WakeUp at the start, ns.
pub const FIRST_WAKE_UP_NS: u64 = 50_000_000;

/// What the handshake is for.
#[derive(Debug, Clone, PartialEq)]
pub enum Goal {
    /// Set the device up and leave it measuring.
    Setup(SetupRequest),
    /// Ask who the device is (probing with this baud rate first) and leave it measuring,
    /// changing nothing of its configuration.
    Identify(Option<u32>),
}

/// What the handshake ended with.
#[derive(Debug, Clone, PartialEq)]
pub enum Finished {
    /// A [`Goal::Setup`]: the device measures with this configuration.
    Setup(DeviceInfo),
    /// A [`Goal::Identify`]: who the device is.
    Identify(DeviceIdentity),
}

/// What the I/O side must do.
// A few per step, carried out at once: boxing the message would buy nothing (as the
// emulator's `Action`).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Send this message.
    Send(Message),
    /// Set the port to this baud rate (Bd) and drop what was received at the old one.
    SetBaud(u32),
}

/// A request waiting for its reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    Did,
    Product,
    Firmware,
    /// Leave a device that is not ours measuring (then fail).
    LeaveOther,
    Outputs,
    SetBaudrate,
    Measure,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Waiting for a power-up WakeUp.
    FirstWake,
    /// GoToConfig at `bauds[index]`; `heard`: a frame arrived since the first attempt.
    Probe {
        index: usize,
        attempt: u32,
        heard: bool,
        after_reset: bool,
    },
    /// The Reset fallback: waiting for the WakeUp.
    ResetWake { index: usize },
    /// A request.
    Request { step: Step, tries_left: u32 },
    /// The baud-rate change: waiting for the ResetAck.
    BaudResetAck,
    /// The baud-rate change: waiting for the WakeUp at the new rate.
    BaudWake,
    /// Ended.
    Over,
}

/// The host's handshake with an MTi-10 (see the module docs).
#[derive(Debug)]
pub struct Handshake {
    goal: Goal,
    port: String,
    baud: u32,
    bauds: Vec<u32>,
    phase: Phase,
    deadline: u64,
    device_id: DeviceId,
    product_code: String,
    firmware: FirmwareRev,
    applied: Vec<OutputSetting>,
    outcome: Option<Result<Finished, DeviceError>>,
}

impl Handshake {
    /// A handshake for `goal` on the port `port` opened at `baud` (Bd); it begins with
    /// [`start`](Self::start).
    pub fn new(goal: Goal, port: &str, baud: u32) -> Self {
        let wanted = match &goal {
            Goal::Setup(r) => r.baud,
            Goal::Identify(b) => *b,
        };
        let mut bauds = vec![baud];
        for b in wanted.into_iter().chain(PROBE_BAUDS) {
            if !bauds.contains(&b) {
                bauds.push(b);
            }
        }
        Self {
            goal,
            port: port.to_owned(),
            baud,
            bauds,
            phase: Phase::FirstWake,
            deadline: 0,
            device_id: DeviceId(0),
            product_code: String::new(),
            firmware: FirmwareRev {
                major: 0,
                minor: 0,
                revision: 0,
                build: None,
            },
            applied: Vec::new(),
            outcome: None,
        }
    }

    /// Starts at `now_ns`: waits briefly for a power-up WakeUp (a device that just powered up
    /// must be answered within 500 ms).
    pub fn start(&mut self, now_ns: u64) -> Vec<Command> {
        if let Goal::Setup(r) = &self.goal
            && r.outputs.is_empty()
        {
            self.fail(DeviceError::NoOutputs);
            return Vec::new();
        }
        self.phase = Phase::FirstWake;
        self.deadline = now_ns + FIRST_WAKE_UP_NS;
        Vec::new()
    }

    /// The port's baud rate now, Bd.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// When [`tick`](Self::tick) must be called at the latest, ns (`None` once over).
    pub fn deadline(&self) -> Option<u64> {
        (self.phase != Phase::Over).then_some(self.deadline)
    }

    /// Whether the handshake is over ([`outcome`](Self::outcome) then holds its result).
    pub fn is_over(&self) -> bool {
        self.phase == Phase::Over
    }

    /// The result once over.
    pub fn outcome(&self) -> Option<&Result<Finished, DeviceError>> {
        self.outcome.as_ref()
    }

    /// Takes the result once over.
    pub fn take_outcome(&mut self) -> Option<Result<Finished, DeviceError>> {
        self.outcome.take()
    }

    fn fail(&mut self, e: DeviceError) {
        self.phase = Phase::Over;
        self.outcome = Some(Err(e));
    }

    fn finish(&mut self, f: Finished) {
        self.phase = Phase::Over;
        self.outcome = Some(Ok(f));
    }

    /// A frame arrived at `now_ns`: its message, or `None` if its payload did not decode (it
    /// still shows that the baud rate is right).
    pub fn on_frame(&mut self, msg: Option<Message>, now_ns: u64) -> Vec<Command> {
        if let Phase::Probe { heard, .. } = &mut self.phase {
            *heard = true;
        }
        let Some(msg) = msg else {
            return Vec::new();
        };
        let mut out = Vec::new();
        if msg == Message::WakeUp {
            tracing::debug!("WakeUp from the device; answering WakeUpAck");
            out.push(Command::Send(Message::WakeUpAck));
        }
        if let Message::Error { code, .. } = msg {
            self.device_error(code);
            return out;
        }
        out.extend(self.on_message(msg, now_ns));
        out
    }

    /// The device answered the current request with an Error.
    fn device_error(&mut self, code: ErrorCode) {
        let Some(request) = self.current_request() else {
            return;
        };
        let mut detail = String::new();
        match (self.phase, &self.goal) {
            (
                Phase::Request {
                    step: Step::LeaveOther,
                    ..
                },
                _,
            ) => {
                // its answer does not matter: the device is not ours
                self.other_device();
                return;
            }
            (
                Phase::Request {
                    step: Step::Measure,
                    ..
                },
                Goal::Setup(_),
            ) if code == ErrorCode::DATA_OVERFLOW => {
                let rate = output::packet_rate(&self.applied).unwrap_or(0);
                detail = format!(
                    "; the outputs need {} bytes per frame × {rate} Hz × 10 bits = {} Bd, \
                     the line runs at {} Bd",
                    output::frame_len(&self.applied),
                    output::required_baud(&self.applied),
                    self.baud
                );
            }
            _ => {}
        }
        self.fail(DeviceError::Device {
            request,
            code,
            detail,
        });
    }

    /// The request the current phase waits on, for messages.
    fn current_request(&self) -> Option<&'static str> {
        Some(match self.phase {
            Phase::FirstWake => "WakeUp",
            Phase::Probe { .. } => "GoToConfig",
            Phase::ResetWake { .. } | Phase::BaudResetAck | Phase::BaudWake => "Reset",
            Phase::Request { step, .. } => step_message(step, &self.goal).name(),
            Phase::Over => return None,
        })
    }

    fn on_message(&mut self, msg: Message, now_ns: u64) -> Vec<Command> {
        match (self.phase, msg) {
            (Phase::FirstWake, Message::WakeUp) => self.probe(0, false, now_ns),
            (Phase::Probe { .. }, Message::GoToConfigAck) => {
                tracing::debug!(baud = self.baud, "device in config state");
                self.request(Step::Did, now_ns)
            }
            (Phase::ResetWake { index }, Message::WakeUp) => self.attempt(index, 1, true, now_ns),
            (Phase::BaudResetAck, Message::ResetAck) => {
                self.phase = Phase::BaudWake;
                self.deadline = now_ns + WAKE_UP_TIMEOUT_NS;
                let want = self.baud_wanted().unwrap_or(self.baud);
                self.baud = want;
                vec![Command::SetBaud(want)]
            }
            (Phase::BaudWake, Message::WakeUp) => self.request(Step::Measure, now_ns),
            (Phase::Request { step, .. }, m) => self.reply(step, m, now_ns),
            _ => Vec::new(),
        }
    }

    /// Time passed: a wait that reached its deadline moves on.
    pub fn tick(&mut self, now_ns: u64) -> Vec<Command> {
        if self.phase == Phase::Over || now_ns < self.deadline {
            return Vec::new();
        }
        match self.phase {
            Phase::FirstWake => self.probe(0, false, now_ns),
            Phase::Probe {
                index,
                attempt,
                heard,
                after_reset,
            } => {
                if !heard {
                    // Nothing valid at this rate: the baud rate is wrong (or nobody is there).
                    if after_reset {
                        self.no_config_state();
                        return Vec::new();
                    }
                    return self.probe(index + 1, false, now_ns);
                }
                if attempt < CONFIG_TRIES {
                    tracing::debug!(attempt, "GoToConfig ignored while streaming; retrying");
                    return self.attempt(index, attempt + 1, after_reset, now_ns);
                }
                if after_reset {
                    self.no_config_state();
                    return Vec::new();
                }
                tracing::info!(
                    baud = self.baud,
                    "the device ignores GoToConfig while streaming; resetting it"
                );
                self.phase = Phase::ResetWake { index };
                self.deadline = now_ns + WAKE_UP_TIMEOUT_NS;
                vec![Command::Send(Message::Reset)]
            }
            Phase::ResetWake { .. } => {
                self.no_config_state();
                Vec::new()
            }
            Phase::Request { step, tries_left } => {
                if tries_left > 0 {
                    self.phase = Phase::Request {
                        step,
                        tries_left: tries_left - 1,
                    };
                    self.deadline = now_ns + REPLY_TIMEOUT_NS;
                    return vec![Command::Send(step_message(step, &self.goal))];
                }
                if step == Step::LeaveOther {
                    // its answer does not matter: the device is not ours
                    self.other_device();
                    return Vec::new();
                }
                let tries = u64::from(step_tries(step));
                self.fail(DeviceError::Timeout {
                    port: self.port.clone(),
                    request: step_message(step, &self.goal).name(),
                    timeout_ms: REPLY_TIMEOUT_NS / 1_000_000 * tries,
                });
                Vec::new()
            }
            Phase::BaudResetAck => {
                // no ResetAck: the device may have rebooted anyway; wait for its WakeUp
                self.on_message(Message::ResetAck, now_ns)
            }
            Phase::BaudWake => {
                self.fail(DeviceError::Timeout {
                    port: self.port.clone(),
                    request: "Reset (WakeUp at the new baud rate)",
                    timeout_ms: WAKE_UP_TIMEOUT_NS / 1_000_000,
                });
                Vec::new()
            }
            Phase::Over => Vec::new(),
        }
    }

    fn no_config_state(&mut self) {
        self.fail(DeviceError::NoConfigState {
            port: self.port.clone(),
            tries: CONFIG_TRIES * 2,
        });
    }

    fn other_device(&mut self) {
        if let Goal::Setup(SetupRequest {
            device_id: Some(want),
            ..
        }) = self.goal
        {
            self.fail(DeviceError::OtherDevice {
                port: self.port.clone(),
                found: self.device_id,
                wanted: want,
            });
        }
    }

    /// Probes `bauds[index]` (the first GoToConfig), or gives up when none is left.
    fn probe(&mut self, index: usize, after_reset: bool, now_ns: u64) -> Vec<Command> {
        let Some(&b) = self.bauds.get(index) else {
            let tried = self
                .bauds
                .iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(", ");
            self.fail(DeviceError::NoAnswer {
                port: self.port.clone(),
                tried,
            });
            return Vec::new();
        };
        let mut out = Vec::new();
        if b != self.baud {
            self.baud = b;
            out.push(Command::SetBaud(b));
        }
        out.extend(self.attempt(index, 1, after_reset, now_ns));
        if let Phase::Probe { heard, .. } = &mut self.phase {
            *heard = false;
        }
        out
    }

    /// GoToConfig attempt `attempt` at `bauds[index]`.
    fn attempt(
        &mut self,
        index: usize,
        attempt: u32,
        after_reset: bool,
        now_ns: u64,
    ) -> Vec<Command> {
        let heard = match self.phase {
            Phase::Probe {
                heard,
                index: i,
                after_reset: a,
                ..
            } if i == index && a == after_reset => heard,
            _ => false,
        };
        self.phase = Phase::Probe {
            index,
            attempt,
            heard,
            after_reset,
        };
        self.deadline = now_ns + CONFIG_ACK_TIMEOUT_NS;
        vec![Command::Send(Message::GoToConfig)]
    }

    /// Sends the request of `step` (the first of its tries).
    fn request(&mut self, step: Step, now_ns: u64) -> Vec<Command> {
        self.phase = Phase::Request {
            step,
            tries_left: step_tries(step) - 1,
        };
        self.deadline = now_ns + REPLY_TIMEOUT_NS;
        vec![Command::Send(step_message(step, &self.goal))]
    }

    fn baud_wanted(&self) -> Option<u32> {
        match &self.goal {
            Goal::Setup(r) => r.baud,
            Goal::Identify(_) => None,
        }
    }

    /// A message while `step` waits for its reply.
    fn reply(&mut self, step: Step, m: Message, now_ns: u64) -> Vec<Command> {
        match (step, m) {
            (Step::Did, Message::DeviceId(id)) => {
                self.device_id = id;
                self.request(Step::Product, now_ns)
            }
            (Step::Product, Message::ProductCode(p)) => {
                self.product_code = p;
                self.request(Step::Firmware, now_ns)
            }
            (Step::Firmware, Message::FirmwareRev(f)) => {
                self.firmware = f;
                self.identified(now_ns)
            }
            (Step::LeaveOther, Message::GoToMeasurementAck) => {
                self.other_device();
                Vec::new()
            }
            (Step::Outputs, Message::OutputConfiguration(applied)) => {
                self.outputs_applied(applied, now_ns)
            }
            (Step::SetBaudrate, Message::BaudrateAck(_)) => {
                self.phase = Phase::BaudResetAck;
                self.deadline = now_ns + REPLY_TIMEOUT_NS;
                vec![Command::Send(Message::Reset)]
            }
            (Step::Measure, Message::GoToMeasurementAck) => {
                let identity = DeviceIdentity {
                    device_id: self.device_id,
                    product_code: self.product_code.clone(),
                    firmware: self.firmware,
                    baud: self.baud,
                };
                match &self.goal {
                    Goal::Identify(_) => self.finish(Finished::Identify(identity)),
                    Goal::Setup(_) => {
                        let applied = std::mem::take(&mut self.applied);
                        let packet_rate_hz = output::packet_rate(&applied).unwrap_or(0);
                        self.finish(Finished::Setup(DeviceInfo {
                            device_id: identity.device_id,
                            product_code: identity.product_code,
                            firmware: identity.firmware,
                            baud: self.baud,
                            applied,
                            packet_rate_hz,
                        }));
                    }
                }
                Vec::new()
            }
            _ => Vec::new(),
        }
    }

    /// The device said who it is: on to the setup (or back to measuring).
    fn identified(&mut self, now_ns: u64) -> Vec<Command> {
        let Goal::Setup(req) = &self.goal else {
            return self.request(Step::Measure, now_ns);
        };
        let id = self.device_id;
        tracing::info!(
            port = %self.port,
            baud = self.baud,
            device_id = %id,
            product = %self.product_code,
            firmware = %self.firmware,
            kind = id.device_type().name(),
            "device found"
        );
        if let Some(want) = req.device_id
            && want != id
        {
            // Not ours: leave it measuring, as a driver of its own may expect it.
            self.phase = Phase::Request {
                step: Step::LeaveOther,
                tries_left: 0,
            };
            self.deadline = now_ns + REPLY_TIMEOUT_NS;
            return vec![Command::Send(Message::GoToMeasurement)];
        }
        if !id.is_mti10_series() {
            tracing::warn!(device_id = %id, "not an MTi-10 series device; trying anyway");
        }
        self.request(Step::Outputs, now_ns)
    }

    fn outputs_applied(&mut self, applied: Vec<OutputSetting>, now_ns: u64) -> Vec<Command> {
        tracing::info!(applied = %output::describe(&applied), "output configuration applied");
        if let Goal::Setup(req) = &self.goal
            && applied != req.outputs
        {
            tracing::warn!(
                requested = %output::describe(&req.outputs),
                applied = %output::describe(&applied),
                "the device changed the requested output configuration"
            );
        }
        self.applied = applied;
        match self.baud_wanted() {
            Some(want) if want != self.baud => {
                if BaudCode::from_bps(want).is_none() {
                    self.fail(DeviceError::UnsupportedBaud(want));
                    return Vec::new();
                }
                tracing::info!(
                    from = self.baud,
                    to = want,
                    "changing the device's baud rate"
                );
                self.request(Step::SetBaudrate, now_ns)
            }
            _ => self.request(Step::Measure, now_ns),
        }
    }
}

/// The message a step sends.
fn step_message(step: Step, goal: &Goal) -> Message {
    match step {
        Step::Did => Message::ReqDid,
        Step::Product => Message::ReqProductCode,
        Step::Firmware => Message::ReqFwRev,
        Step::LeaveOther | Step::Measure => Message::GoToMeasurement,
        Step::Outputs => match goal {
            Goal::Setup(r) => Message::SetOutputConfiguration(r.outputs.clone()),
            Goal::Identify(_) => Message::ReqOutputConfiguration,
        },
        Step::SetBaudrate => match goal {
            Goal::Setup(SetupRequest { baud: Some(b), .. }) => {
                Message::SetBaudrate(BaudCode::from_bps(*b).unwrap_or(BaudCode::B115200))
            }
            _ => Message::ReqBaudrate,
        },
    }
}

/// How often a step's request is sent before it times out.
fn step_tries(step: Step) -> u32 {
    match step {
        Step::LeaveOther => 1,
        _ => 2,
    }
}
