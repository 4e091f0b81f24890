//! Xbus, the MTi serial protocol (see `docs/xbus.md`): framing, messages and MTData2, with no
//! I/O inside.
//!
//! - [`frame`]: `FA FF MID LEN [EXT] DATA CS` framing, checksum, the streaming
//!   [`FrameDecoder`] with its resync rule and counters.
//! - [`mtdata2`]: MTData2 packets (all four precisions, coordinate bits), the decoded
//!   [`MtData2`] struct and the MTData2 encoder, all generated from one table of the data
//!   types: adding a type is one row (see the [`mtdata2`] module docs).
//! - [`messages`]: the typed [`Message`] of every MID, both directions.
//! - [`output`]: the requestable outputs ([`output::Output`]), the output configuration built
//!   from them and its wire arithmetic (frame length, line rate needed).
//! - `json` (feature `json`): `decode_to_json`, the `mti-driver decode` tool.
//!
//! Nothing here panics on input bytes: malformed input yields typed errors or is skipped and
//! counted.

pub mod frame;
#[cfg(feature = "json")]
pub mod json;
pub mod messages;
pub mod mtdata2;
pub mod output;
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
