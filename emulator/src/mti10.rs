//! The MTi-10's message handling, without I/O: states, replies, output-configuration
//! clamping and the bandwidth check.

use mti_xbus::output;
use mti_xbus::{
    BaudCode, Configuration, ConfiguredDevice, DataType, DeviceId, ErrorCode, FirmwareRev, Message,
    OutputSetting,
};

/// The emulated device id: series 0x6 (MTi-10 series) in bits 20–23, type 1 (IMU) in 24–27.
pub const DEVICE_ID: DeviceId = DeviceId(0x0160_0A3F);
/// The emulated product code.
pub const PRODUCT_CODE: &str = "MTi-10-2A5G4";
/// The emulated firmware revision.
pub const FIRMWARE: FirmwareRev = FirmwareRev {
    major: 1,
    minor: 8,
    revision: 2,
    build: None,
};
/// Highest output rate of the 10-series, Hz.
pub const MAX_RATE_HZ: u16 = 2000;
/// How long the device waits for WakeUpAck before it starts measuring, ns.
pub const WAKE_UP_WINDOW_NS: u64 = 500_000_000;
/// How long a Reset takes until the WakeUp, ns.
pub const REBOOT_NS: u64 = 200_000_000;

/// The device's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Rebooting; WakeUp is sent at `until` (ns).
    Booting {
        /// `CLOCK_MONOTONIC` ns of the WakeUp.
        until: u64,
    },
    /// WakeUp sent; measuring starts at `deadline` (ns) unless WakeUpAck comes first.
    WakeUp {
        /// `CLOCK_MONOTONIC` ns.
        deadline: u64,
    },
    /// Config state: accepts settings.
    Config,
    /// Streaming MTData2.
    Measurement,
}

/// What the I/O loop must do after a message.
// Replies are built and sent at once, a few per message: boxing them would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Send this message.
    Send(Message),
    /// The device reboots now (after the replies before it are sent): restart the clocks,
    /// apply a pending baud rate.
    Reboot,
    /// Measurement starts now.
    StartMeasuring,
}

/// The emulated device's settings and state.
#[derive(Debug, Clone)]
pub struct Mti10 {
    /// Current state.
    pub state: State,
    /// The applied output configuration.
    pub outputs: Vec<OutputSetting>,
    /// Line rate, Bd.
    pub baud: u32,
    /// A baud rate set but not yet applied (takes effect at the next Reset), Bd.
    pub pending_baud: Option<u32>,
    /// GoToConfig messages still to ignore while measuring (fault injection).
    pub ignore_goto_config: u32,
    /// The device id it answers ReqDID with (default [`DEVICE_ID`]).
    pub device_id: DeviceId,
}

/// The largest divisor of 2000 Hz not above `rate` (at least 1 Hz).
pub fn supported_rate(rate: u16) -> u16 {
    let r = rate.clamp(1, MAX_RATE_HZ);
    (1..=r)
        .rev()
        .find(|d| MAX_RATE_HZ.is_multiple_of(*d))
        .unwrap_or(1)
}

/// Whether the MTi-10 (an IMU without orientation filter) can output this type.
pub fn supported_type(t: DataType) -> bool {
    matches!(
        t,
        DataType::Temperature
            | DataType::UtcTime
            | DataType::PacketCounter
            | DataType::SampleTimeFine
            | DataType::SampleTimeCoarse
            | DataType::DeltaV
            | DataType::Acceleration
            | DataType::AccelerationHr
            | DataType::RateOfTurn
            | DataType::DeltaQ
            | DataType::RateOfTurnHr
            | DataType::MagneticField
            | DataType::StatusByte
            | DataType::StatusWord
    )
}

/// What the device applies of a requested configuration: unsupported types dropped,
/// duplicates dropped, rates rounded down to a divisor of 2000 Hz (0xFFFF kept).
pub fn clamp(requested: &[OutputSetting]) -> Vec<OutputSetting> {
    let mut out: Vec<OutputSetting> = Vec::new();
    for s in requested {
        let Some(t) = s.xdi.data_type() else { continue };
        if !supported_type(t) || out.iter().any(|o| o.xdi.data_type() == Some(t)) {
            continue;
        }
        let rate = if s.rate == OutputSetting::EVERY_PACKET {
            s.rate
        } else {
            supported_rate(s.rate)
        };
        out.push(OutputSetting { xdi: s.xdi, rate });
    }
    out
}

impl Mti10 {
    /// A device with the default outputs at `rate_hz`, at `baud`, booting at `now_ns`.
    pub fn new(rate_hz: u16, baud: u32, now_ns: u64) -> Self {
        Self {
            state: State::Booting { until: now_ns },
            outputs: output::build(
                supported_rate(rate_hz),
                &output::Output::ALL,
                mti_xbus::Precision::Float32,
            ),
            baud,
            pending_baud: None,
            ignore_goto_config: 0,
            device_id: DEVICE_ID,
        }
    }

    /// The packet rate of the applied configuration, Hz.
    pub fn packet_rate(&self) -> Option<u16> {
        output::packet_rate(&self.outputs)
    }

    /// Why measurement cannot start: Error 53 without a packet rate, 41 when the line rate
    /// cannot carry the outputs.
    fn measurement_error(&self) -> Option<ErrorCode> {
        if self.packet_rate().is_none() {
            Some(ErrorCode::OUTPUT_CONFIG_ERROR)
        } else if output::required_baud(&self.outputs) > u64::from(self.baud) {
            Some(ErrorCode::DATA_OVERFLOW)
        } else {
            None
        }
    }

    fn error(code: ErrorCode) -> Action {
        Action::Send(Message::Error {
            code,
            detail: Vec::new(),
        })
    }

    fn start_measuring(&mut self) -> Vec<Action> {
        match self.measurement_error() {
            Some(code) => {
                self.state = State::Config;
                vec![Self::error(code)]
            }
            None => {
                self.state = State::Measurement;
                vec![
                    Action::Send(Message::Configuration(self.configuration())),
                    Action::StartMeasuring,
                ]
            }
        }
    }

    /// Timed transitions at `now_ns`: the WakeUp after a boot, measuring after an unanswered
    /// WakeUp.
    pub fn tick(&mut self, now_ns: u64) -> Vec<Action> {
        match self.state {
            State::Booting { until } if now_ns >= until => {
                if let Some(b) = self.pending_baud.take() {
                    self.baud = b;
                }
                self.state = State::WakeUp {
                    deadline: now_ns + WAKE_UP_WINDOW_NS,
                };
                vec![Action::Send(Message::WakeUp)]
            }
            State::WakeUp { deadline } if now_ns >= deadline => self.start_measuring(),
            _ => Vec::new(),
        }
    }

    /// The next instant (ns) at which [`tick`](Self::tick) has something to do.
    pub fn next_timer(&self) -> Option<u64> {
        match self.state {
            State::Booting { until } => Some(until),
            State::WakeUp { deadline } => Some(deadline),
            _ => None,
        }
    }

    /// The Configuration message (118 bytes) for the current settings.
    pub fn configuration(&self) -> Configuration {
        let rate = u32::from(self.packet_rate().unwrap_or(100).max(1));
        Configuration {
            master_device_id: self.device_id,
            sampling_period: (115_200 / rate).min(u32::from(u16::MAX)) as u16,
            output_skip_factor: 0,
            sync_in_mode: 0,
            sync_in_skip_factor: 0,
            sync_in_offset: 0,
            date: *b"20240101",
            time: *b"00000000",
            reserved: [0; 64],
            devices: vec![ConfiguredDevice {
                device_id: self.device_id,
                data_length: output::payload_len(&self.outputs).min(usize::from(u16::MAX)) as u16,
                output_mode: 0,
                output_settings: 0,
                reserved: [0; 8],
            }],
        }
    }

    /// Handles one message from the host at `now_ns`; `None` for a frame whose payload did
    /// not decode.
    pub fn handle(&mut self, msg: Option<Message>, now_ns: u64) -> Vec<Action> {
        let send = |m| vec![Action::Send(m)];
        let config = self.state == State::Config;
        match (self.state, msg) {
            (State::Booting { .. }, _) => Vec::new(),
            (State::WakeUp { .. }, Some(Message::WakeUpAck)) => {
                self.state = State::Config;
                Vec::new()
            }
            (_, Some(Message::WakeUpAck)) => Vec::new(),
            (_, Some(Message::GoToConfig)) => {
                if self.state == State::Measurement && self.ignore_goto_config > 0 {
                    self.ignore_goto_config -= 1;
                    return Vec::new();
                }
                self.state = State::Config;
                send(Message::GoToConfigAck)
            }
            (_, Some(Message::GoToMeasurement)) => {
                let mut a = self.start_measuring();
                if self.state == State::Measurement {
                    a.insert(0, Action::Send(Message::GoToMeasurementAck));
                }
                a
            }
            (_, Some(Message::Reset)) => {
                self.state = State::Booting {
                    until: now_ns + REBOOT_NS,
                };
                vec![Action::Send(Message::ResetAck), Action::Reboot]
            }
            (_, Some(Message::ReqDid)) => send(Message::DeviceId(self.device_id)),
            (_, Some(Message::ReqProductCode)) => send(Message::ProductCode(PRODUCT_CODE.into())),
            (_, Some(Message::ReqFwRev)) => send(Message::FirmwareRev(FIRMWARE)),
            (_, Some(Message::ReqBaudrate)) => send(Message::BaudrateAck(Some(
                BaudCode::from_bps(self.baud).unwrap_or(BaudCode::B115200),
            ))),
            (_, Some(Message::ReqOutputConfiguration)) => {
                send(Message::OutputConfiguration(self.outputs.clone()))
            }
            (_, Some(Message::ReqConfiguration)) => {
                send(Message::Configuration(self.configuration()))
            }
            (_, Some(Message::SetBaudrate(code))) if config => match code.bps() {
                Some(b) => {
                    self.pending_baud = Some(b);
                    send(Message::BaudrateAck(None))
                }
                None => vec![Self::error(ErrorCode::BAUD_RATE_INVALID)],
            },
            (_, Some(Message::SetOutputConfiguration(req))) if config => {
                self.outputs = clamp(&req);
                send(Message::OutputConfiguration(self.outputs.clone()))
            }
            _ => vec![Self::error(ErrorCode::INVALID_MESSAGE)],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mti_xbus::{Precision, Xdi};

    #[test]
    fn states_acks_and_errors() {
        let mut d = Mti10::new(100, 115_200, 0);
        assert_eq!(d.tick(0), vec![Action::Send(Message::WakeUp)]);
        assert!(d.tick(1).is_empty());
        d.handle(Some(Message::WakeUpAck), 2);
        assert_eq!(d.state, State::Config);
        assert_eq!(
            d.handle(Some(Message::ReqDid), 3),
            vec![Action::Send(Message::DeviceId(DEVICE_ID))]
        );
        assert!(DEVICE_ID.is_mti10_series());
        assert_eq!(DEVICE_ID.type_nibble(), 1);
        assert_eq!(
            d.handle(
                Some(Message::Unknown {
                    mid: 0x77,
                    payload: vec![]
                }),
                4
            ),
            vec![Action::Send(Message::Error {
                code: ErrorCode::INVALID_MESSAGE,
                detail: vec![]
            })]
        );
        // clamping: 300 Hz → 250 Hz, quaternion dropped, precision kept
        let req = vec![
            OutputSetting {
                xdi: Xdi(0x4023),
                rate: 300,
            },
            OutputSetting {
                xdi: Xdi(0x2010),
                rate: 100,
            },
        ];
        let a = d.handle(Some(Message::SetOutputConfiguration(req)), 5);
        let applied = vec![OutputSetting {
            xdi: Xdi(0x4023),
            rate: 250,
        }];
        assert_eq!(a, vec![Action::Send(Message::OutputConfiguration(applied))]);
        // 1000 Hz of everything in float64 does not fit 115200 Bd: Error 41
        d.outputs = output::build(1000, &output::Output::ALL, Precision::Float64);
        let a = d.handle(Some(Message::GoToMeasurement), 6);
        assert_eq!(
            a,
            vec![Action::Send(Message::Error {
                code: ErrorCode::DATA_OVERFLOW,
                detail: vec![]
            })]
        );
        assert_eq!(d.state, State::Config);
        d.baud = 921_600;
        d.outputs = output::build(1000, &output::Output::ALL, Precision::Float32);
        let a = d.handle(Some(Message::GoToMeasurement), 7);
        assert_eq!(a[0], Action::Send(Message::GoToMeasurementAck));
        assert_eq!(d.state, State::Measurement);
        assert_eq!(supported_rate(2001), 2000);
        assert_eq!(supported_rate(0), 1);
        assert_eq!(supported_rate(399), 250);
    }
}
