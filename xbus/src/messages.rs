//! Typed Xbus messages (every MID of `docs/xbus.md`), decoded from and encoded to frames.
//!
//! The messages are declared once, in the `messages!` table of this file: the [`mid`]
//! constants, [`mid_name`], [`Message::mid`] and the variants of the messages without payload
//! (with their decoding and encoding) come from its rows. A message without payload is one
//! row, e.g. `RUN_SELF_TEST = 0x24, "RunSelfTest", empty RunSelfTest;`; one with a
//! payload is a row with its variant's pattern, the variant, and its payload codec in
//! [`Message::decode`] and [`Message::encode_payload`].

use std::fmt;

use thiserror::Error;

use super::frame::{Frame, FrameError, encode_frame};
use super::mtdata2::{DataType, MtData2, MtData2EncodeError, MtData2Error, Xdi};

/// A device id. Bits 20–23 are the series (0x6 for the MTi-10 series), bits 24–27 the type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DeviceId(pub u32);

/// The product type in bits 24–27 of a [`DeviceId`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DeviceType {
    /// 1: IMU (MTi-10, MTi-100).
    Imu,
    /// 2: VRU (MTi-20, MTi-200).
    Vru,
    /// 3: AHRS (MTi-30, MTi-300).
    Ahrs,
    /// Any other nibble.
    Other(u8),
}

impl DeviceType {
    /// `IMU`, `VRU`, `AHRS` or `other`.
    pub fn name(self) -> &'static str {
        match self {
            DeviceType::Imu => "IMU",
            DeviceType::Vru => "VRU",
            DeviceType::Ahrs => "AHRS",
            DeviceType::Other(_) => "other",
        }
    }
}

impl DeviceId {
    /// Series nibble, bits 20–23.
    pub fn series(self) -> u8 {
        ((self.0 >> 20) & 0xF) as u8
    }

    /// Whether the series nibble is 0x6 (MTi-10 series: MTi-10/20/30).
    pub fn is_mti10_series(self) -> bool {
        self.series() == 0x6
    }

    /// Type nibble, bits 24–27.
    pub fn type_nibble(self) -> u8 {
        ((self.0 >> 24) & 0xF) as u8
    }

    /// Product type from bits 24–27.
    pub fn device_type(self) -> DeviceType {
        match self.type_nibble() {
            1 => DeviceType::Imu,
            2 => DeviceType::Vru,
            3 => DeviceType::Ahrs,
            n => DeviceType::Other(n),
        }
    }
}

impl fmt::Display for DeviceId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:08X}", self.0)
    }
}

/// Firmware revision: 3 bytes (major, minor, revision); newer firmware appends a u32 build
/// number and a u32 source-repository revision (11 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FirmwareRev {
    /// Major version.
    pub major: u8,
    /// Minor version.
    pub minor: u8,
    /// Revision.
    pub revision: u8,
    /// Build number and repository revision of the 11-byte form.
    pub build: Option<(u32, u32)>,
}

impl fmt::Display for FirmwareRev {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}.{}", self.major, self.minor, self.revision)?;
        if let Some((build, rev)) = self.build {
            write!(f, " build {build} rev {rev}")?;
        }
        Ok(())
    }
}

/// A SetBaudrate code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BaudCode(pub u8);

impl BaudCode {
    /// 921600 Bd (the code the device reports; also accepted: [`Self::B921600_ALT`]).
    pub const B921600: BaudCode = BaudCode(0x80);
    /// 921600 Bd, the newer code 0x0A.
    pub const B921600_ALT: BaudCode = BaudCode(0x0A);
    /// 460800 Bd.
    pub const B460800: BaudCode = BaudCode(0x00);
    /// 230400 Bd.
    pub const B230400: BaudCode = BaudCode(0x01);
    /// 115200 Bd, the default.
    pub const B115200: BaudCode = BaudCode(0x02);
    /// 57600 Bd.
    pub const B57600: BaudCode = BaudCode(0x04);
    /// 38400 Bd.
    pub const B38400: BaudCode = BaudCode(0x05);
    /// 19200 Bd.
    pub const B19200: BaudCode = BaudCode(0x07);
    /// 9600 Bd.
    pub const B9600: BaudCode = BaudCode(0x09);
    /// 2000000 Bd.
    pub const B2M: BaudCode = BaudCode(0x0C);
    /// 4000000 Bd.
    pub const B4M: BaudCode = BaudCode(0x0D);

    /// The line rate (Bd) of this code, `None` for codes not in `docs/xbus.md`.
    pub fn bps(self) -> Option<u32> {
        Some(match self.0 {
            0x80 | 0x0A => 921_600,
            0x00 => 460_800,
            0x01 => 230_400,
            0x02 => 115_200,
            0x04 => 57_600,
            0x05 => 38_400,
            0x07 => 19_200,
            0x09 => 9_600,
            0x0C => 2_000_000,
            0x0D => 4_000_000,
            _ => return None,
        })
    }

    /// The code for a line rate (Bd); 921600 maps to 0x80.
    pub fn from_bps(bps: u32) -> Option<Self> {
        Some(BaudCode(match bps {
            921_600 => 0x80,
            460_800 => 0x00,
            230_400 => 0x01,
            115_200 => 0x02,
            57_600 => 0x04,
            38_400 => 0x05,
            19_200 => 0x07,
            9_600 => 0x09,
            2_000_000 => 0x0C,
            4_000_000 => 0x0D,
            _ => return None,
        }))
    }
}

/// An Error message code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ErrorCode(pub u8);

impl ErrorCode {
    /// 3: the sampling period is invalid.
    pub const INVALID_PERIOD: ErrorCode = ErrorCode(3);
    /// 4: the message is invalid or not implemented.
    pub const INVALID_MESSAGE: ErrorCode = ErrorCode(4);
    /// 30: timer overflow during measurement.
    pub const TIMER_OVERFLOW: ErrorCode = ErrorCode(30);
    /// 32: the baud rate is not in the valid range.
    pub const BAUD_RATE_INVALID: ErrorCode = ErrorCode(32);
    /// 33: an invalid parameter was supplied.
    pub const INVALID_PARAMETER: ErrorCode = ErrorCode(33);
    /// 40: the device reported an internal error.
    pub const DEVICE_ERROR: ErrorCode = ErrorCode(40);
    /// 41: more output than the baud rate carries.
    pub const DATA_OVERFLOW: ErrorCode = ErrorCode(41);
    /// 42: the sample buffer overflowed during a communication outage.
    pub const BUFFER_OVERFLOW: ErrorCode = ErrorCode(42);
    /// 53: erroneous output configuration; the device cannot go to measurement.
    pub const OUTPUT_CONFIG_ERROR: ErrorCode = ErrorCode(53);

    /// Short name (`InvalidMessage`, `DataOverflow`, …), `Unknown` for other codes.
    pub fn name(self) -> &'static str {
        match self.0 {
            3 => "InvalidPeriod",
            4 => "InvalidMessage",
            30 => "TimerOverflow",
            32 => "BaudRateInvalid",
            33 => "InvalidParameter",
            40 => "DeviceError",
            41 => "DataOverflow",
            42 => "BufferOverflow",
            53 => "OutputConfigurationError",
            _ => "Unknown",
        }
    }

    /// What the code means and what to do about it.
    pub fn explanation(self) -> &'static str {
        match self.0 {
            3 => "invalid period: the requested sampling period is not supported",
            4 => {
                "invalid message: the device does not know this message or does not accept it \
                 in its current state (config vs. measurement); check the MID and the state"
            }
            30 => "timer overflow during measurement",
            32 => "baud rate invalid: the requested baud rate code is not supported by the device",
            33 => {
                "invalid parameter: a value in the message is out of range or not allowed \
                 (e.g. an unknown XDI or rate in an output configuration)"
            }
            40 => "device error: the device reported an internal fault; try updating the firmware",
            41 => {
                "data overflow: the configured outputs need more bandwidth than the baud rate \
                 carries; lower the output rate (or the number of outputs) or raise the baud rate"
            }
            42 => {
                "buffer overflow: the device's sample buffer filled during a communication \
                 outage; samples were lost"
            }
            53 => {
                "output configuration error: the output configuration is invalid, so the device \
                 cannot go to measurement; send a valid SetOutputConfiguration"
            }
            _ => "unknown error code",
        }
    }
}

impl fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "error {} ({}): {}",
            self.0,
            self.name(),
            self.explanation()
        )
    }
}

/// One output of an output configuration: an XDI (with precision and coordinate bits) and
/// its rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct OutputSetting {
    /// The output.
    pub xdi: Xdi,
    /// Rate (Hz); [`OutputSetting::EVERY_PACKET`] = in every packet.
    pub rate: u16,
}

impl OutputSetting {
    /// Rate value meaning "in every packet" (0xFFFF).
    pub const EVERY_PACKET: u16 = 0xFFFF;
    /// Most outputs one configuration holds.
    pub const MAX_OUTPUTS: usize = 32;
}

/// One device entry of a [`Configuration`] (20 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConfiguredDevice {
    /// Device id.
    pub device_id: DeviceId,
    /// Legacy MTData length (bytes).
    pub data_length: u16,
    /// Legacy output mode bits.
    pub output_mode: u16,
    /// Legacy output settings bits.
    pub output_settings: u32,
    /// Reserved bytes, kept as received.
    pub reserved: [u8; 8],
}

/// The Configuration message (0x0D): 98 bytes + 20 per device (118 for one device). Layout as
/// in the MT Low-Level Communication Protocol: master id, sampling period, skip factor, SyncIn
/// mode/skip/offset, date, time, 64 reserved bytes, device count, devices.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Configuration {
    /// Master device id.
    pub master_device_id: DeviceId,
    /// Sampling period in ticks of 1/115200 s (legacy).
    pub sampling_period: u16,
    /// Output skip factor (legacy).
    pub output_skip_factor: u16,
    /// SyncIn mode.
    pub sync_in_mode: u16,
    /// SyncIn skip factor.
    pub sync_in_skip_factor: u16,
    /// SyncIn offset (raw, device-specific ticks).
    pub sync_in_offset: u32,
    /// Date, ASCII `YYYYMMDD`.
    pub date: [u8; 8],
    /// Time, ASCII `HHMMSSHH`.
    pub time: [u8; 8],
    /// Reserved bytes, kept as received.
    pub reserved: [u8; 64],
    /// The devices.
    pub devices: Vec<ConfiguredDevice>,
}

impl Configuration {
    /// Bytes before the device list.
    pub const HEADER_LEN: usize = 98;
    /// Bytes per device entry.
    pub const DEVICE_LEN: usize = 20;
}

/// Errors decoding or encoding a typed message.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MessageError {
    /// The payload length does not fit the message.
    #[error("{name} (MID {mid:#04x}): payload of {len} bytes, expected {expected}")]
    BadLength {
        /// MID.
        mid: u8,
        /// Message name.
        name: &'static str,
        /// Payload length (bytes).
        len: usize,
        /// What the message takes.
        expected: &'static str,
    },
    /// An invalid MTData2 payload.
    #[error("MTData2: {0}")]
    MtData2(#[from] MtData2Error),
    /// An MTData2 payload that cannot be encoded.
    #[error("MTData2: {0}")]
    MtData2Encode(#[from] MtData2EncodeError),
    /// A frame that cannot be encoded.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// A message that has no valid encoding (e.g. a SetOutputConfiguration with no or more
    /// than 32 outputs).
    #[error("cannot encode {name}: {reason}")]
    Unencodable {
        /// Message name.
        name: &'static str,
        /// Why.
        reason: &'static str,
    },
}

/// The Xbus messages, declared once: each row is `CONST = MID, "name", …` and either
/// `empty Variant` (a message without payload: its [`Message`] variant, decoding and encoding
/// come from the row) or `[patterns]` (the [`Message`] variants carrying this MID, whose
/// payload codec is written out in [`Message::decode`] and [`Message::encode_payload`]). From
/// this table come the [`mid`] constants, [`mid_name`], [`Message::mid`], the empty variants
/// of [`Message`] and their codec; the variants with a payload are given after the rows.
macro_rules! messages {
    (
        rows {$(
            $(#[$doc:meta])*
            $konst:ident = $value:literal, $name:literal,
                $( [$($pat:pat),+] )? $( empty $empty:ident )?;
        )*}
        payload_variants { $($variants:tt)* }
    ) => {
        /// Message identifiers.
        pub mod mid {
            $( $(#[$doc])* pub const $konst: u8 = $value; )*
        }

        /// A typed Xbus message.
        // MTData2 stays inline: decoding the sample stream through `Message` must not
        // allocate.
        #[allow(clippy::large_enum_variant)]
        #[derive(Debug, Clone, PartialEq)]
        pub enum Message {
            $( $(
                #[doc = concat!($name, " (MID ", stringify!($value), "), no payload.")]
                $empty,
            )? )*
            $($variants)*
        }

        /// The name of a MID as used by the decode tool, `None` for unknown MIDs. MIDs shared
        /// by a request and a set (0x18, 0xC0) are named by their payload in
        /// [`Message::name`].
        pub fn mid_name(m: u8) -> Option<&'static str> {
            match m {
                $( mid::$konst => Some($name), )*
                _ => None,
            }
        }

        impl Message {
            /// The MID of this message.
            pub fn mid(&self) -> u8 {
                match self {
                    $(
                        $( $( $pat => mid::$konst, )+ )?
                        $( Message::$empty => mid::$konst, )?
                    )*
                    Message::Unknown { mid, .. } => *mid,
                }
            }

            /// The message without payload that `mid` identifies, if it is one.
            fn empty_of(mid: u8) -> Option<Message> {
                match mid {
                    $( $( mid::$konst => Some(Message::$empty), )? )*
                    _ => None,
                }
            }

        }

        /// The pattern of the table's messages without payload.
        macro_rules! empty_messages {
            () => { $( $( | Message::$empty )? )* };
        }
    };
}

messages! {
    rows {
        /// ReqDID: request the device id (host → device), empty.
        REQ_DID = 0x00, "ReqDID", empty ReqDid;
        /// DeviceID: u32 device id (device → host).
        DEVICE_ID = 0x01, "DeviceID", [Message::DeviceId(_)];
        /// ReqConfiguration, empty.
        REQ_CONFIGURATION = 0x0C, "ReqConfiguration", empty ReqConfiguration;
        /// Configuration: 118 bytes.
        CONFIGURATION = 0x0D, "Configuration", [Message::Configuration(_)];
        /// GoToMeasurement (host → device), empty.
        GO_TO_MEASUREMENT = 0x10, "GoToMeasurement", empty GoToMeasurement;
        /// GoToMeasurementAck (device → host), empty.
        GO_TO_MEASUREMENT_ACK = 0x11, "GoToMeasurementAck", empty GoToMeasurementAck;
        /// ReqFWRev: request the firmware revision, empty.
        REQ_FW_REV = 0x12, "ReqFWRev", empty ReqFwRev;
        /// FirmwareRev: 3 or 11 bytes.
        FIRMWARE_REV = 0x13, "FirmwareRev", [Message::FirmwareRev(_)];
        /// ReqBaudrate (empty) / SetBaudrate (1 byte code).
        SET_BAUDRATE = 0x18, "SetBaudrate", [Message::ReqBaudrate, Message::SetBaudrate(_)];
        /// Reply to Req/SetBaudrate: the current code, or empty for a set.
        SET_BAUDRATE_ACK = 0x19, "SetBaudrateAck", [Message::BaudrateAck(_)];
        /// ReqProductCode, empty.
        REQ_PRODUCT_CODE = 0x1C, "ReqProductCode", empty ReqProductCode;
        /// ProductCode: ASCII, space padded.
        PRODUCT_CODE = 0x1D, "ProductCode", [Message::ProductCode(_)];
        /// GoToConfig (host → device), empty.
        GO_TO_CONFIG = 0x30, "GoToConfig", empty GoToConfig;
        /// GoToConfigAck (device → host), empty.
        GO_TO_CONFIG_ACK = 0x31, "GoToConfigAck", empty GoToConfigAck;
        /// MTData2: the samples.
        MT_DATA2 = 0x36, "MTData2", [Message::MtData2(_)];
        /// WakeUp (device → host, after power-up or Reset), empty.
        WAKE_UP = 0x3E, "WakeUp", empty WakeUp;
        /// WakeUpAck (host → device): keeps the device in config state; empty.
        WAKE_UP_ACK = 0x3F, "WakeUpAck", empty WakeUpAck;
        /// Reset (host → device), empty: the device reboots and sends WakeUp.
        RESET = 0x40, "Reset", empty Reset;
        /// ResetAck (device → host), empty.
        RESET_ACK = 0x41, "ResetAck", empty ResetAck;
        /// Error: 1 byte code (+ optional detail).
        ERROR = 0x42, "Error", [Message::Error { .. }];
        /// ReqOutputConfiguration (empty) / SetOutputConfiguration (list).
        SET_OUTPUT_CONFIGURATION = 0xC0, "SetOutputConfiguration",
            [Message::ReqOutputConfiguration, Message::SetOutputConfiguration(_)];
        /// OutputConfiguration: what the device applied.
        SET_OUTPUT_CONFIGURATION_ACK = 0xC1, "OutputConfiguration",
            [Message::OutputConfiguration(_)];
    }
    payload_variants {
        /// 0x01.
        DeviceId(DeviceId),
        /// 0x1D: the product code, trailing spaces and NULs removed (padded to 20 bytes with
        /// spaces when encoded).
        ProductCode(String),
        /// 0x13.
        FirmwareRev(FirmwareRev),
        /// 0x18, empty: ask the current baud rate.
        ReqBaudrate,
        /// 0x18, 1 byte: set the baud rate (applies after Reset).
        SetBaudrate(BaudCode),
        /// 0x19: `Some(code)` answers ReqBaudrate, `None` acknowledges SetBaudrate.
        BaudrateAck(Option<BaudCode>),
        /// 0xC0, empty: ask the output configuration.
        ReqOutputConfiguration,
        /// 0xC0, 1–32 outputs.
        SetOutputConfiguration(Vec<OutputSetting>),
        /// 0xC1: the configuration the device applied.
        OutputConfiguration(Vec<OutputSetting>),
        /// 0x0D.
        Configuration(Configuration),
        /// 0x42.
        Error {
            /// The code.
            code: ErrorCode,
            /// Bytes after the code (e.g. the detail of a DeviceError), usually empty.
            detail: Vec<u8>,
        },
        /// 0x36. Encoded with the outputs present in float32, ENU, in XDI order, then the
        /// unknown packets; use [`MtData2::encode`] to choose outputs and precisions.
        MtData2(MtData2),
        /// Any other MID.
        Unknown {
            /// MID.
            mid: u8,
            /// Payload.
            payload: Vec<u8>,
        },
    }
}

fn be_u16(d: &[u8], at: usize) -> u16 {
    match d.get(at..at + 2) {
        Some(&[a, b]) => u16::from_be_bytes([a, b]),
        _ => 0,
    }
}

fn be_u32(d: &[u8], at: usize) -> u32 {
    match d.get(at..at + 4) {
        Some(&[a, b, c, e]) => u32::from_be_bytes([a, b, c, e]),
        _ => 0,
    }
}

fn arr<const N: usize>(d: &[u8], at: usize) -> [u8; N] {
    let mut out = [0u8; N];
    if let Some(s) = d.get(at..at + N) {
        out.copy_from_slice(s);
    }
    out
}

fn decode_outputs(payload: &[u8]) -> Option<Vec<OutputSetting>> {
    let (chunks, rest) = payload.as_chunks::<4>();
    if !rest.is_empty() || chunks.len() > OutputSetting::MAX_OUTPUTS {
        return None;
    }
    Some(
        chunks
            .iter()
            .map(|&[a, b, c, d]| OutputSetting {
                xdi: Xdi(u16::from_be_bytes([a, b])),
                rate: u16::from_be_bytes([c, d]),
            })
            .collect(),
    )
}

fn decode_configuration(p: &[u8]) -> Option<Configuration> {
    let n = p.len().checked_sub(Configuration::HEADER_LEN)?;
    if n % Configuration::DEVICE_LEN != 0 || n == 0 {
        return None;
    }
    let count = n / Configuration::DEVICE_LEN;
    if usize::from(be_u16(p, 96)) != count {
        return None;
    }
    let devices = (0..count)
        .map(|i| {
            let o = Configuration::HEADER_LEN + i * Configuration::DEVICE_LEN;
            ConfiguredDevice {
                device_id: DeviceId(be_u32(p, o)),
                data_length: be_u16(p, o + 4),
                output_mode: be_u16(p, o + 6),
                output_settings: be_u32(p, o + 8),
                reserved: arr(p, o + 12),
            }
        })
        .collect();
    Some(Configuration {
        master_device_id: DeviceId(be_u32(p, 0)),
        sampling_period: be_u16(p, 4),
        output_skip_factor: be_u16(p, 6),
        sync_in_mode: be_u16(p, 8),
        sync_in_skip_factor: be_u16(p, 10),
        sync_in_offset: be_u32(p, 12),
        date: arr(p, 16),
        time: arr(p, 24),
        reserved: arr(p, 32),
        devices,
    })
}

impl Message {
    /// Decodes the payload of a message with identifier `mid`.
    ///
    /// # Errors
    /// [`MessageError::BadLength`] when the payload does not fit the MID,
    /// [`MessageError::MtData2`] for a malformed MTData2 payload.
    pub fn decode(mid: u8, payload: &[u8]) -> Result<Self, MessageError> {
        let bad = |expected: &'static str| MessageError::BadLength {
            mid,
            name: mid_name(mid).unwrap_or("Unknown"),
            len: payload.len(),
            expected,
        };
        let empty = |m: Message| {
            if payload.is_empty() {
                Ok(m)
            } else {
                Err(bad("0"))
            }
        };
        if let Some(m) = Message::empty_of(mid) {
            return empty(m);
        }
        match mid {
            mid::DEVICE_ID => match *payload {
                [a, b, c, d] => Ok(Message::DeviceId(DeviceId(u32::from_be_bytes([
                    a, b, c, d,
                ])))),
                _ => Err(bad("4")),
            },
            mid::PRODUCT_CODE => {
                let s = String::from_utf8_lossy(payload);
                Ok(Message::ProductCode(
                    s.trim_end_matches([' ', '\0']).to_owned(),
                ))
            }
            mid::FIRMWARE_REV => match *payload {
                [major, minor, revision] => Ok(Message::FirmwareRev(FirmwareRev {
                    major,
                    minor,
                    revision,
                    build: None,
                })),
                [major, minor, revision, ..] if payload.len() == 11 => {
                    Ok(Message::FirmwareRev(FirmwareRev {
                        major,
                        minor,
                        revision,
                        build: Some((be_u32(payload, 3), be_u32(payload, 7))),
                    }))
                }
                _ => Err(bad("3 or 11")),
            },
            mid::SET_BAUDRATE => match *payload {
                [] => Ok(Message::ReqBaudrate),
                [c] => Ok(Message::SetBaudrate(BaudCode(c))),
                _ => Err(bad("0 or 1")),
            },
            mid::SET_BAUDRATE_ACK => match *payload {
                [] => Ok(Message::BaudrateAck(None)),
                [c] => Ok(Message::BaudrateAck(Some(BaudCode(c)))),
                _ => Err(bad("0 or 1")),
            },
            mid::SET_OUTPUT_CONFIGURATION => {
                if payload.is_empty() {
                    return Ok(Message::ReqOutputConfiguration);
                }
                decode_outputs(payload)
                    .map(Message::SetOutputConfiguration)
                    .ok_or_else(|| bad("4 × n, n ≤ 32"))
            }
            mid::SET_OUTPUT_CONFIGURATION_ACK => decode_outputs(payload)
                .map(Message::OutputConfiguration)
                .ok_or_else(|| bad("4 × n, n ≤ 32")),
            mid::CONFIGURATION => decode_configuration(payload)
                .map(Message::Configuration)
                .ok_or_else(|| bad("98 + 20 × devices (118)")),
            mid::ERROR => match payload.split_first() {
                Some((&c, rest)) => Ok(Message::Error {
                    code: ErrorCode(c),
                    detail: rest.to_vec(),
                }),
                None => Err(bad("≥ 1")),
            },
            mid::MT_DATA2 => Ok(Message::MtData2(MtData2::decode(payload)?)),
            _ => Ok(Message::Unknown {
                mid,
                payload: payload.to_vec(),
            }),
        }
    }

    /// Decodes a frame.
    ///
    /// # Errors
    /// As [`Message::decode`].
    pub fn from_frame(frame: &Frame<'_>) -> Result<Self, MessageError> {
        Self::decode(frame.mid, frame.payload)
    }

    /// The name the decode tool prints (`MTData2`, `DeviceID`, `ReqBaudrate`, …).
    pub fn name(&self) -> &'static str {
        match self {
            Message::ReqBaudrate => "ReqBaudrate",
            Message::BaudrateAck(Some(_)) => "ReqBaudrateAck",
            Message::ReqOutputConfiguration => "ReqOutputConfiguration",
            m => mid_name(m.mid()).unwrap_or("Unknown"),
        }
    }

    /// Appends the payload (no header, no checksum) to `out`. On error `out` may hold a
    /// partial payload.
    ///
    /// # Errors
    /// [`MessageError::Unencodable`] for an output list of 0 (Set) or more than 32 outputs,
    /// [`MessageError::MtData2Encode`] for MTData2 values that do not encode.
    pub fn encode_payload(&self, out: &mut Vec<u8>) -> Result<(), MessageError> {
        match self {
            empty_messages!() => {}
            Message::ReqBaudrate | Message::BaudrateAck(None) | Message::ReqOutputConfiguration => {
            }
            Message::DeviceId(id) => out.extend_from_slice(&id.0.to_be_bytes()),
            Message::ProductCode(s) => {
                out.extend_from_slice(s.as_bytes());
                out.extend(std::iter::repeat_n(b' ', 20usize.saturating_sub(s.len())));
            }
            Message::FirmwareRev(f) => {
                out.extend_from_slice(&[f.major, f.minor, f.revision]);
                if let Some((build, rev)) = f.build {
                    out.extend_from_slice(&build.to_be_bytes());
                    out.extend_from_slice(&rev.to_be_bytes());
                }
            }
            Message::SetBaudrate(c) | Message::BaudrateAck(Some(c)) => out.push(c.0),
            Message::SetOutputConfiguration(list) | Message::OutputConfiguration(list) => {
                let set = matches!(self, Message::SetOutputConfiguration(_));
                if list.len() > OutputSetting::MAX_OUTPUTS || (set && list.is_empty()) {
                    return Err(MessageError::Unencodable {
                        name: self.name(),
                        reason: "an output configuration holds 1 to 32 outputs",
                    });
                }
                for s in list {
                    out.extend_from_slice(&s.xdi.0.to_be_bytes());
                    out.extend_from_slice(&s.rate.to_be_bytes());
                }
            }
            Message::Configuration(c) => {
                let Ok(count) = u16::try_from(c.devices.len()) else {
                    return Err(MessageError::Unencodable {
                        name: "Configuration",
                        reason: "too many devices",
                    });
                };
                if count == 0 {
                    return Err(MessageError::Unencodable {
                        name: "Configuration",
                        reason: "a configuration lists at least one device",
                    });
                }
                out.extend_from_slice(&c.master_device_id.0.to_be_bytes());
                out.extend_from_slice(&c.sampling_period.to_be_bytes());
                out.extend_from_slice(&c.output_skip_factor.to_be_bytes());
                out.extend_from_slice(&c.sync_in_mode.to_be_bytes());
                out.extend_from_slice(&c.sync_in_skip_factor.to_be_bytes());
                out.extend_from_slice(&c.sync_in_offset.to_be_bytes());
                out.extend_from_slice(&c.date);
                out.extend_from_slice(&c.time);
                out.extend_from_slice(&c.reserved);
                out.extend_from_slice(&count.to_be_bytes());
                for d in &c.devices {
                    out.extend_from_slice(&d.device_id.0.to_be_bytes());
                    out.extend_from_slice(&d.data_length.to_be_bytes());
                    out.extend_from_slice(&d.output_mode.to_be_bytes());
                    out.extend_from_slice(&d.output_settings.to_be_bytes());
                    out.extend_from_slice(&d.reserved);
                }
            }
            Message::Error { code, detail } => {
                out.push(code.0);
                out.extend_from_slice(detail);
            }
            Message::MtData2(m) => {
                let mut xdis: Vec<Xdi> = DataType::ALL
                    .into_iter()
                    .filter(|&t| m.value_of(t).is_some())
                    .map(|t| Xdi(Xdi::of(t).0 | m.coord_of(t).map_or(0, |c| c.bits())))
                    .collect();
                xdis.extend(m.unknown.iter().map(|p| p.xdi));
                m.encode(&xdis, out)?;
            }
            Message::Unknown { payload, .. } => out.extend_from_slice(payload),
        }
        Ok(())
    }

    /// Appends the whole frame to `out`.
    ///
    /// # Errors
    /// As [`Message::encode_payload`], plus [`MessageError::Frame`] for a payload over 65535
    /// bytes.
    pub fn encode(&self, out: &mut Vec<u8>) -> Result<(), MessageError> {
        let mut payload = Vec::new();
        self.encode_payload(&mut payload)?;
        encode_frame(self.mid(), &payload, out)?;
        Ok(())
    }

    /// The whole frame as a new vector.
    ///
    /// # Errors
    /// As [`Message::encode`].
    pub fn to_frame(&self) -> Result<Vec<u8>, MessageError> {
        let mut out = Vec::new();
        self.encode(&mut out)?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every MID of the table is named, and a message without payload decodes from an empty
    /// payload, refuses a byte, and encodes back to its MID with nothing.
    #[test]
    fn every_row_of_the_table_is_named_and_empty_messages_round_trip() {
        let mut named = 0;
        for m in 0..=u8::MAX {
            let Some(name) = mid_name(m) else { continue };
            named += 1;
            if let Some(msg) = Message::empty_of(m) {
                assert_eq!(Message::decode(m, &[]), Ok(msg.clone()), "{name}");
                assert!(Message::decode(m, &[0]).is_err(), "{name}");
                assert_eq!(msg.mid(), m, "{name}");
                assert_eq!(msg.name(), name);
                let mut payload = Vec::new();
                msg.encode_payload(&mut payload).unwrap();
                assert!(payload.is_empty(), "{name}");
            }
        }
        assert_eq!(named, 22);
        assert_eq!(mid_name(mid::MT_DATA2), Some("MTData2"));
        assert_eq!(Message::ReqBaudrate.mid(), mid::SET_BAUDRATE);
        assert!(matches!(
            Message::decode(0x99, &[1]),
            Ok(Message::Unknown { mid: 0x99, .. })
        ));
    }
}
