//! Xbus, the MTi serial protocol (see `docs/xbus.md`): framing, messages and MTData2, with no
//! I/O inside.
//!
//! - [`frame`]: `FA FF MID LEN [EXT] DATA CS` framing, checksum, the streaming
//!   [`FrameDecoder`] with its resync rule and counters.
//! - [`mtdata2`]: MTData2 packets (all four precisions, coordinate bits), the decoded
//!   [`MtData2`] struct and the MTData2 encoder, all generated from one table of the data
//!   types: adding a type is one row (see the [`mtdata2`] module docs).
//! - [`messages`]: the typed [`Message`] of every MID, both directions.
//! - `json` (feature `json`): `decode_to_json`, the `mti-driver decode` tool.
//!
//! Nothing here panics on input bytes: malformed input yields typed errors or is skipped and
//! counted.
//!
//! ```
//! use mti_xbus::{FrameDecoder, Message, mid};
//!
//! # fn main() -> Result<(), mti_xbus::MessageError> {
//! let mut wire = vec![0x00, 0xFA]; // line noise before the frame
//! Message::GoToConfig.encode(&mut wire)?;
//! assert_eq!(&wire[2..], &[0xFA, 0xFF, 0x30, 0x00, 0xD1]);
//!
//! let mut decoder = FrameDecoder::new();
//! decoder.push(&wire[..4]); // bytes arrive split anywhere
//! assert!(decoder.next_frame().is_none());
//! decoder.push(&wire[4..]);
//! let frame = decoder.next_frame().expect("one whole frame");
//! assert_eq!(frame.mid, mid::GO_TO_CONFIG);
//! assert_eq!(Message::from_frame(&frame)?, Message::GoToConfig);
//! assert_eq!(decoder.stats().bytes_skipped, 2);
//! # Ok(())
//! # }
//! ```

pub mod frame;
#[cfg(feature = "json")]
pub mod json;
pub mod messages;
pub mod mtdata2;
pub mod typical;

pub use frame::{
    DEFAULT_MAX_PAYLOAD, DecoderStats, Frame, FrameDecoder, FrameError, checksum, encode_frame,
    frame_bytes, parse_frame,
};
#[cfg(feature = "json")]
pub use json::{DecodeSummary, DecodeToJsonError, decode_to_json, frame_to_json, write_frame_json};
pub use messages::{
    BaudCode, Configuration, ConfiguredDevice, DeviceId, DeviceType, ErrorCode, FirmwareRev,
    Message, MessageError, OutputSetting, mid, mid_name,
};
pub use mtdata2::{
    CoordSys, DataType, MtData2, MtData2EncodeError, MtData2Error, Packet, PacketValue, Precision,
    RawPacket, UtcTime, Value, Xdi, encode_mtdata2, encode_packet, packets,
};
