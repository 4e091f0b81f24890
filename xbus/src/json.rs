//! The decode tool: a captured Xbus byte stream to one JSON object per message.

use std::fmt;
use std::io::{self, BufWriter, Read, Write};

use serde::Serialize;
use serde::ser::{SerializeMap, SerializeSeq};
use serde_json::{Value as Json, json};
use thiserror::Error;

use super::frame::{DecoderStats, Frame, FrameDecoder};
use super::messages::{Message, OutputSetting, mid};
use super::mtdata2::{MtData2Error, Packet, UtcTime, Value, Xdi, packets};

/// What [`decode_to_json`] saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecodeSummary {
    /// Valid frames (checksum correct), one JSON line each.
    pub frames: u64,
    /// Frame candidates rejected for their checksum.
    pub bad_checksums: u64,
    /// Frame candidates rejected for an impossible length.
    pub bad_headers: u64,
    /// Bytes not part of any valid frame (bytes).
    pub bytes_skipped: u64,
    /// Valid frames whose payload did not decode (printed with an `error` field).
    pub malformed: u64,
}

impl DecodeSummary {
    fn from_stats(s: DecoderStats, malformed: u64) -> Self {
        DecodeSummary {
            frames: s.frames,
            bad_checksums: s.bad_checksums,
            bad_headers: s.bad_headers,
            bytes_skipped: s.bytes_skipped,
            malformed,
        }
    }
}

impl fmt::Display for DecodeSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} frames ({} malformed), {} bad checksums, {} bad headers, {} bytes skipped",
            self.frames, self.malformed, self.bad_checksums, self.bad_headers, self.bytes_skipped
        )
    }
}

/// Errors of [`decode_to_json`]: only I/O; bad input bytes are counted, never fatal.
#[derive(Debug, Error)]
pub enum DecodeToJsonError {
    /// Reading the input failed.
    #[error("reading input: {0}")]
    Read(#[source] io::Error),
    /// Writing the output failed.
    #[error("writing output: {0}")]
    Write(#[source] io::Error),
}

/// Lower-case hex of `bytes`, no separators.
pub fn hex(bytes: &[u8]) -> String {
    let mut s = String::with_capacity(bytes.len() * 2);
    for &b in bytes {
        for nibble in [b >> 4, b & 0xF] {
            s.push(char::from_digit(u32::from(nibble), 16).unwrap_or('0'));
        }
    }
    s
}

struct FloatList<'a>(&'a [f64]);

impl Serialize for FloatList<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.0.len()))?;
        for v in self.0 {
            seq.serialize_element(v)?;
        }
        seq.end()
    }
}

fn utc_json(t: &UtcTime) -> Json {
    json!({
        "year": t.year, "month": t.month, "day": t.day,
        "hour": t.hour, "minute": t.minute, "second": t.second,
        "ns": t.ns, "flags": t.flags,
    })
}

/// The MTData2 packets of a payload as a JSON map, in wire order.
struct MtData2Json<'a>(&'a [u8]);

impl Serialize for MtData2Json<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(None)?;
        for p in packets(self.0) {
            let Ok(p) = p else { break };
            let key = match p.xdi.data_type() {
                Some(t) => t.name().to_owned(),
                None => p.xdi.hex(),
            };
            match p.value() {
                Ok(Some(Value::U8(x))) => map.serialize_entry(&key, &x)?,
                Ok(Some(Value::U16(x))) => map.serialize_entry(&key, &x)?,
                Ok(Some(Value::U32(x))) => map.serialize_entry(&key, &x)?,
                Ok(Some(Value::Utc(t))) => map.serialize_entry(&key, &utc_json(&t))?,
                Ok(Some(Value::Floats(f))) => {
                    // Single-valued float types (Temperature) print as a number.
                    match f.as_slice() {
                        [v] => map.serialize_entry(&key, v)?,
                        vals => map.serialize_entry(&key, &FloatList(vals))?,
                    }
                }
                Ok(None) | Err(_) => map.serialize_entry(&key, &hex(p.data))?,
            }
        }
        map.end()
    }
}

/// Checks every packet of an MTData2 payload.
fn validate_mtdata2(payload: &[u8]) -> Result<(), MtData2Error> {
    for p in packets(payload) {
        let p: Packet<'_> = p?;
        p.value()?;
    }
    Ok(())
}

fn outputs_json(list: &[OutputSetting]) -> Json {
    Json::Array(
        list.iter()
            .map(|o| {
                json!({
                    "xdi": o.xdi.hex(),
                    "name": o.xdi.data_type().map_or_else(|| o.xdi.hex(), |t| t.name().to_owned()),
                    "precision": o.xdi.precision().name(),
                    "coord": o.xdi.coord_sys().name(),
                    "rate": o.rate,
                    "every_packet": o.rate == OutputSetting::EVERY_PACKET,
                })
            })
            .collect(),
    )
}

/// The `data` object of a non-MTData2 message.
pub fn message_data_json(m: &Message) -> Json {
    match m {
        Message::DeviceId(id) => json!({
            "device_id": id.0,
            "hex": id.to_string(),
            "series": id.series(),
            "mti10_series": id.is_mti10_series(),
            "type": id.device_type().name(),
        }),
        Message::ProductCode(s) => json!({ "product_code": s }),
        Message::FirmwareRev(f) => {
            let mut o = json!({
                "major": f.major, "minor": f.minor, "revision": f.revision,
                "version": f.to_string(),
            });
            if let (Some((build, rev)), Some(map)) = (f.build, o.as_object_mut()) {
                map.insert("build".into(), json!(build));
                map.insert("repo_revision".into(), json!(rev));
            }
            o
        }
        Message::SetBaudrate(c) | Message::BaudrateAck(Some(c)) => {
            json!({ "code": c.0, "bps": c.bps() })
        }
        Message::SetOutputConfiguration(l) | Message::OutputConfiguration(l) => {
            json!({ "outputs": outputs_json(l) })
        }
        Message::Configuration(c) => json!({
            "master_device_id": c.master_device_id.to_string(),
            "sampling_period": c.sampling_period,
            "output_skip_factor": c.output_skip_factor,
            "sync_in_mode": c.sync_in_mode,
            "sync_in_skip_factor": c.sync_in_skip_factor,
            "sync_in_offset": c.sync_in_offset,
            "date": String::from_utf8_lossy(&c.date),
            "time": String::from_utf8_lossy(&c.time),
            "devices": c.devices.iter().map(|d| json!({
                "device_id": d.device_id.to_string(),
                "data_length": d.data_length,
                "output_mode": d.output_mode,
                "output_settings": d.output_settings,
            })).collect::<Vec<_>>(),
        }),
        Message::Error { code, detail } => {
            let mut o = json!({
                "code": code.0, "name": code.name(), "explanation": code.explanation(),
            });
            if let (false, Some(map)) = (detail.is_empty(), o.as_object_mut()) {
                map.insert("detail".into(), json!(hex(detail)));
            }
            o
        }
        Message::Unknown { payload, .. } => json!({ "raw": hex(payload) }),
        Message::MtData2(_) => json!({}),
        _ => json!({}),
    }
}

#[derive(Serialize)]
struct Line<'a, T: Serialize> {
    mid: &'a str,
    data: T,
}

#[derive(Serialize)]
struct ErrorLine<'a> {
    mid: &'a str,
    error: String,
    raw: String,
}

/// Writes the JSON line of one frame (with trailing newline). Returns whether its payload
/// decoded (`false`: an `error` line was written instead, with the payload as `raw` hex).
///
/// # Errors
/// Only I/O errors of `out`.
pub fn write_frame_json(frame: &Frame<'_>, out: &mut impl Write) -> io::Result<bool> {
    let ok = if frame.mid == mid::MT_DATA2 {
        match validate_mtdata2(frame.payload) {
            Ok(()) => {
                serde_json::to_writer(
                    &mut *out,
                    &Line {
                        mid: "MTData2",
                        data: MtData2Json(frame.payload),
                    },
                )?;
                true
            }
            Err(e) => {
                write_error(&mut *out, "MTData2", &e.to_string(), frame.payload)?;
                false
            }
        }
    } else {
        match Message::from_frame(frame) {
            Ok(m) => {
                let name = match &m {
                    Message::Unknown { mid, .. } => format!("{mid:#04x}"),
                    m => m.name().to_owned(),
                };
                serde_json::to_writer(
                    &mut *out,
                    &Line {
                        mid: &name,
                        data: message_data_json(&m),
                    },
                )?;
                true
            }
            Err(e) => {
                let name = super::messages::mid_name(frame.mid).unwrap_or("Unknown");
                write_error(&mut *out, name, &e.to_string(), frame.payload)?;
                false
            }
        }
    };
    out.write_all(b"\n")?;
    Ok(ok)
}

fn write_error(out: &mut impl Write, mid: &str, error: &str, payload: &[u8]) -> io::Result<()> {
    serde_json::to_writer(
        out,
        &ErrorLine {
            mid,
            error: error.to_owned(),
            raw: hex(payload),
        },
    )?;
    Ok(())
}

/// The JSON object [`decode_to_json`] prints for one frame.
pub fn frame_to_json(frame: &Frame<'_>) -> Json {
    let mut buf = Vec::new();
    // Writing to a Vec cannot fail, and the output is valid JSON by construction.
    let _ = write_frame_json(frame, &mut buf);
    serde_json::from_slice(&buf).unwrap_or(Json::Null)
}

/// Decodes a captured Xbus byte stream and prints one JSON object per message, one per line:
/// `{"mid": "MTData2", "data": {"PacketCounter": 42581, "Acceleration": [x, y, z], …}}` with
/// the names of `docs/xbus.md` (unknown XDIs as `"0x1234": "<hex>"`); other messages as
/// `{"mid": "<name>", "data": {…}}`; a valid frame whose payload does not decode as
/// `{"mid": …, "error": …, "raw": "<hex>"}`. Garbage and bad frames are skipped and counted.
///
/// # Errors
/// Only I/O errors reading `input` or writing `out`.
pub fn decode_to_json(
    mut input: impl Read,
    out: impl Write,
) -> Result<DecodeSummary, DecodeToJsonError> {
    let mut out = BufWriter::with_capacity(64 * 1024, out);
    let mut dec = FrameDecoder::new();
    let mut chunk = vec![0u8; 64 * 1024];
    let mut malformed = 0u64;
    loop {
        let n = match input.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(DecodeToJsonError::Read(e)),
        };
        dec.push(chunk.get(..n).unwrap_or_default());
        while let Some(f) = dec.next_frame() {
            if !write_frame_json(&f, &mut out).map_err(DecodeToJsonError::Write)? {
                malformed += 1;
            }
        }
    }
    dec.finish();
    while let Some(f) = dec.next_frame() {
        if !write_frame_json(&f, &mut out).map_err(DecodeToJsonError::Write)? {
            malformed += 1;
        }
    }
    out.flush().map_err(DecodeToJsonError::Write)?;
    Ok(DecodeSummary::from_stats(dec.stats(), malformed))
}

/// The JSON key of an XDI: its `docs/xbus.md` name, or `"0x1234"` when unknown.
pub fn xdi_key(xdi: Xdi) -> String {
    xdi.data_type()
        .map_or_else(|| xdi.hex(), |t| t.name().to_owned())
}
