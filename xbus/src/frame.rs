//! Xbus framing: `FA FF MID LEN [EXT_HI EXT_LO] DATA… CS`, the checksum, a one-shot parser
//! and an incremental streaming decoder that resynchronises after garbage.

use thiserror::Error;

/// The preamble byte that starts every frame.
pub const PREAMBLE: u8 = 0xFA;
/// The bus identifier of the master device (MTi-10/100 always use it).
pub const BUS_ID: u8 = 0xFF;
/// The LEN value announcing that a big-endian u16 extended length follows.
pub const EXTENDED_LEN: u8 = 0xFF;
/// Largest payload (bytes) the streaming decoder accepts by default: the Xsens SDK limit, so a
/// whole frame fits 8192 bytes. `docs/xbus.md` asks for at least 2048.
pub const DEFAULT_MAX_PAYLOAD: usize = 8185;
/// Largest payload (bytes) the wire format can express (the u16 extended length).
pub const MAX_ENCODABLE_PAYLOAD: usize = u16::MAX as usize;
/// Bytes of a frame around its payload with a short length: FA FF MID LEN … CS.
pub const SHORT_OVERHEAD: usize = 5;
/// Bytes of a frame around its payload with an extended length: FA FF MID FF HI LO … CS.
pub const EXTENDED_OVERHEAD: usize = 7;

/// Errors of the one-shot frame parser and of the frame encoder.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FrameError {
    /// The buffer ends before the frame does.
    #[error("truncated frame: need {needed} bytes, have {available}")]
    Truncated {
        /// Bytes the frame needs (or, before the length is known, the header needs).
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// The first two bytes are not `FA FF`.
    #[error("bad preamble/bus id {0:#04x} {1:#04x} (expected 0xfa 0xff)")]
    BadPreamble(u8, u8),
    /// The header claims a payload longer than the configured maximum.
    #[error("payload length {len} exceeds the maximum of {max} bytes")]
    TooLong {
        /// Payload length (bytes) claimed by the header or asked of the encoder.
        len: usize,
        /// The limit (bytes).
        max: usize,
    },
    /// An extended length below 255: the extended form is only used for payloads of 255 bytes
    /// or more, so this header is treated as impossible.
    #[error("extended length {len} below 255 (non-canonical header)")]
    NonCanonicalLength {
        /// The extended length (bytes).
        len: usize,
    },
    /// The bytes after the preamble do not sum to 0 mod 256.
    #[error("bad checksum: bytes after the preamble sum to {sum:#04x}, not 0")]
    BadChecksum {
        /// The sum mod 256 of every byte after the preamble, CS included.
        sum: u8,
    },
}

/// One frame, borrowed from the buffer it was parsed from (zero-copy).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// Message identifier.
    pub mid: u8,
    /// Payload bytes (without header and checksum).
    pub payload: &'a [u8],
}

impl Frame<'_> {
    /// Bytes this frame occupies on the wire, header and checksum included.
    pub fn wire_len(&self) -> usize {
        wire_len(self.payload.len())
    }
}

/// Bytes a frame with a payload of `payload_len` bytes occupies on the wire.
pub fn wire_len(payload_len: usize) -> usize {
    if payload_len < EXTENDED_LEN as usize {
        payload_len + SHORT_OVERHEAD
    } else {
        payload_len + EXTENDED_OVERHEAD
    }
}

/// Sum of `bytes` mod 256.
#[inline]
pub fn byte_sum(bytes: &[u8]) -> u8 {
    // Wide accumulator, so the compiler vectorises the loop; reduced mod 256 at the end.
    let wide: u32 = bytes.iter().map(|&b| u32::from(b)).sum();
    wide as u8
}

/// The checksum byte for a frame whose bytes after the preamble, excluding CS, are `body`
/// (bus id, MID, length field(s) and payload): the value that makes the total 0 mod 256.
pub fn checksum(body: &[u8]) -> u8 {
    byte_sum(body).wrapping_neg()
}

/// Appends the frame `FA FF mid LEN [EXT] payload CS` to `out`. Payloads of 255 bytes or more
/// use the extended length.
///
/// # Errors
/// [`FrameError::TooLong`] when the payload exceeds [`MAX_ENCODABLE_PAYLOAD`] bytes.
pub fn encode_frame(mid: u8, payload: &[u8], out: &mut Vec<u8>) -> Result<(), FrameError> {
    let len = payload.len();
    if len > MAX_ENCODABLE_PAYLOAD {
        return Err(FrameError::TooLong {
            len,
            max: MAX_ENCODABLE_PAYLOAD,
        });
    }
    out.reserve(wire_len(len));
    let start = out.len();
    out.push(PREAMBLE);
    out.push(BUS_ID);
    out.push(mid);
    if len < EXTENDED_LEN as usize {
        out.push(len as u8);
    } else {
        out.push(EXTENDED_LEN);
        out.extend_from_slice(&(len as u16).to_be_bytes());
    }
    out.extend_from_slice(payload);
    let cs = checksum(out.get(start + 1..).unwrap_or_default());
    out.push(cs);
    Ok(())
}

/// The frame `FA FF mid LEN [EXT] payload CS` as a new vector.
///
/// # Errors
/// [`FrameError::TooLong`] when the payload exceeds [`MAX_ENCODABLE_PAYLOAD`] bytes.
pub fn frame_bytes(mid: u8, payload: &[u8]) -> Result<Vec<u8>, FrameError> {
    let mut out = Vec::with_capacity(wire_len(payload.len()));
    encode_frame(mid, payload, &mut out)?;
    Ok(out)
}

/// Where a frame candidate at the start of a buffer stands.
enum Candidate {
    /// A valid frame: MID, payload range within the buffer, total wire length.
    Frame {
        mid: u8,
        start: usize,
        end: usize,
        total: usize,
    },
    /// More bytes are needed to decide.
    Incomplete,
    /// Not `FA FF`.
    NotPreamble,
    /// Length beyond the maximum, or an extended length below 255.
    BadHeader(usize),
    /// Checksum mismatch.
    BadChecksum(u8),
}

/// Examines the frame candidate at the start of `buf` (which is expected to begin with `FA`).
#[inline]
fn examine(buf: &[u8], max_payload: usize) -> Candidate {
    let (Some(&pre), Some(&bid)) = (buf.first(), buf.get(1)) else {
        return match buf.first() {
            Some(&PREAMBLE) | None => Candidate::Incomplete,
            Some(_) => Candidate::NotPreamble,
        };
    };
    if pre != PREAMBLE || bid != BUS_ID {
        return Candidate::NotPreamble;
    }
    let (Some(&mid), Some(&len)) = (buf.get(2), buf.get(3)) else {
        return Candidate::Incomplete;
    };
    let (start, plen) = if len == EXTENDED_LEN {
        let (Some(&hi), Some(&lo)) = (buf.get(4), buf.get(5)) else {
            return Candidate::Incomplete;
        };
        (6, usize::from(u16::from_be_bytes([hi, lo])))
    } else {
        (4, usize::from(len))
    };
    if plen > max_payload || (start == 6 && plen < usize::from(EXTENDED_LEN)) {
        return Candidate::BadHeader(plen);
    }
    let end = start + plen;
    let total = end + 1;
    let Some(body) = buf.get(1..total) else {
        return Candidate::Incomplete;
    };
    let sum = byte_sum(body);
    if sum != 0 {
        return Candidate::BadChecksum(sum);
    }
    Candidate::Frame {
        mid,
        start,
        end,
        total,
    }
}

/// Parses one complete frame at the start of `buf`, returning it and the number of bytes it
/// occupies. Extended lengths from 255 up to [`MAX_ENCODABLE_PAYLOAD`] are accepted.
///
/// # Errors
/// [`FrameError`] when the buffer does not start with a whole valid frame.
pub fn parse_frame(buf: &[u8]) -> Result<(Frame<'_>, usize), FrameError> {
    match examine(buf, MAX_ENCODABLE_PAYLOAD) {
        Candidate::Frame {
            mid,
            start,
            end,
            total,
        } => Ok((
            Frame {
                mid,
                payload: buf.get(start..end).unwrap_or_default(),
            },
            total,
        )),
        Candidate::Incomplete => {
            let needed = match (buf.get(3), buf.get(4), buf.get(5)) {
                (Some(&EXTENDED_LEN), Some(&hi), Some(&lo)) => {
                    usize::from(u16::from_be_bytes([hi, lo])) + EXTENDED_OVERHEAD
                }
                (Some(&EXTENDED_LEN), _, _) => 6,
                (Some(&len), _, _) => usize::from(len) + SHORT_OVERHEAD,
                _ => 4,
            };
            Err(FrameError::Truncated {
                needed,
                available: buf.len(),
            })
        }
        Candidate::NotPreamble => Err(FrameError::BadPreamble(
            buf.first().copied().unwrap_or(0),
            buf.get(1).copied().unwrap_or(0),
        )),
        Candidate::BadHeader(len) if len < usize::from(EXTENDED_LEN) => {
            Err(FrameError::NonCanonicalLength { len })
        }
        Candidate::BadHeader(len) => Err(FrameError::TooLong {
            len,
            max: MAX_ENCODABLE_PAYLOAD,
        }),
        Candidate::BadChecksum(sum) => Err(FrameError::BadChecksum { sum }),
    }
}

/// Counters of a [`FrameDecoder`] since it was created (or [`FrameDecoder::reset_stats`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Valid frames yielded.
    pub frames: u64,
    /// Frame candidates (`FA FF` + plausible header) rejected for their checksum.
    pub bad_checksums: u64,
    /// Frame candidates rejected for an impossible header: a claimed payload over the maximum,
    /// or an extended length below 255.
    pub bad_headers: u64,
    /// Bytes consumed that were not part of a valid frame (bytes; garbage, failed candidates).
    pub bytes_skipped: u64,
    /// Bytes consumed in total (bytes): the wire length of every frame plus `bytes_skipped`.
    pub bytes_consumed: u64,
}

/// Incremental Xbus frame decoder: bytes may arrive split anywhere.
///
/// Push bytes with [`push`](Self::push), then take frames with
/// [`next_frame`](Self::next_frame) until it returns `None`. A rejected candidate (bad
/// checksum, impossible length) makes the scan resume one byte after its preamble, so a false
/// `FA FF` inside a payload never swallows the good frames behind it. Impossible headers are
/// a claimed payload over the maximum and an extended length below 255 (the extended form is
/// only used from 255 bytes on, so such a header is not a frame). At end of input call
/// [`finish`](Self::finish) so a dangling incomplete candidate is given up and the bytes
/// behind its preamble are still scanned.
///
/// The decoder owns one growable buffer that holds at most one partial frame plus the last
/// pushed chunk; yielding a frame allocates nothing.
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    buf: Vec<u8>,
    pos: usize,
    max_payload: usize,
    eof: bool,
    stats: DecoderStats,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// A decoder accepting payloads up to [`DEFAULT_MAX_PAYLOAD`] bytes.
    pub fn new() -> Self {
        Self::with_max_payload(DEFAULT_MAX_PAYLOAD)
    }

    /// A decoder accepting payloads up to `max_payload` bytes (clamped to
    /// [`MAX_ENCODABLE_PAYLOAD`]); longer claimed lengths count as impossible headers.
    pub fn with_max_payload(max_payload: usize) -> Self {
        Self {
            buf: Vec::with_capacity(4096),
            pos: 0,
            max_payload: max_payload.min(MAX_ENCODABLE_PAYLOAD),
            eof: false,
            stats: DecoderStats::default(),
        }
    }

    /// The largest payload (bytes) this decoder accepts.
    pub fn max_payload(&self) -> usize {
        self.max_payload
    }

    /// Appends received bytes. Clears a previous [`finish`](Self::finish).
    pub fn push(&mut self, bytes: &[u8]) {
        if self.pos > 0 {
            if self.pos >= self.buf.len() {
                self.buf.clear();
            } else {
                self.buf.copy_within(self.pos.., 0);
                self.buf.truncate(self.buf.len() - self.pos);
            }
            self.pos = 0;
        }
        self.buf.extend_from_slice(bytes);
        self.eof = false;
    }

    /// Declares the end of input: an incomplete candidate left in the buffer is rejected (its
    /// preamble skipped) and scanning goes on behind it. Further frames may then be taken with
    /// [`next_frame`](Self::next_frame); when it returns `None` every byte has been consumed.
    pub fn finish(&mut self) {
        self.eof = true;
    }

    /// Bytes buffered and not yet consumed (bytes).
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Counters so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Zeroes the counters.
    pub fn reset_stats(&mut self) {
        self.stats = DecoderStats::default();
    }

    /// Drops buffered bytes (uncounted) and the end-of-input mark; keeps the counters.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.pos = 0;
        self.eof = false;
    }

    #[inline]
    fn skip(&mut self, n: usize) {
        self.pos += n;
        self.stats.bytes_skipped += n as u64;
        self.stats.bytes_consumed += n as u64;
    }

    /// The next valid frame in the buffered bytes, or `None` when more bytes are needed (or,
    /// after [`finish`](Self::finish), when all bytes are consumed).
    pub fn next_frame(&mut self) -> Option<Frame<'_>> {
        loop {
            let rest = self.buf.get(self.pos..).unwrap_or_default();
            // Find the next preamble; everything before it is garbage.
            let Some(off) = rest.iter().position(|&b| b == PREAMBLE) else {
                let n = rest.len();
                self.skip(n);
                return None;
            };
            if off > 0 {
                self.skip(off);
            }
            let rest = self.buf.get(self.pos..).unwrap_or_default();
            match examine(rest, self.max_payload) {
                Candidate::Frame {
                    mid,
                    start,
                    end,
                    total,
                } => {
                    let base = self.pos;
                    self.pos += total;
                    self.stats.frames += 1;
                    self.stats.bytes_consumed += total as u64;
                    let payload = self.buf.get(base + start..base + end).unwrap_or_default();
                    return Some(Frame { mid, payload });
                }
                Candidate::Incomplete => {
                    if self.eof {
                        self.skip(1);
                        continue;
                    }
                    return None;
                }
                Candidate::NotPreamble => self.skip(1),
                Candidate::BadHeader(_) => {
                    self.stats.bad_headers += 1;
                    self.skip(1);
                }
                Candidate::BadChecksum(_) => {
                    self.stats.bad_checksums += 1;
                    self.skip(1);
                }
            }
        }
    }

    /// Pushes `bytes` and hands every frame that completes to `on_frame`.
    pub fn push_with(&mut self, bytes: &[u8], mut on_frame: impl FnMut(Frame<'_>)) {
        self.push(bytes);
        while let Some(f) = self.next_frame() {
            on_frame(f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn doc_example_frames_encode() {
        assert_eq!(
            frame_bytes(0x30, &[]).unwrap(),
            [0xFA, 0xFF, 0x30, 0x00, 0xD1]
        );
        assert_eq!(
            frame_bytes(0x18, &[0x80]).unwrap(),
            [0xFA, 0xFF, 0x18, 0x01, 0x80, 0x68]
        );
        assert_eq!(
            frame_bytes(0x42, &[0x04]).unwrap(),
            [0xFA, 0xFF, 0x42, 0x01, 0x04, 0xBA]
        );
    }

    #[test]
    fn extended_length_round_trip() {
        let payload: Vec<u8> = (0..3000u32).map(|i| (i * 7) as u8).collect();
        let f = frame_bytes(0x36, &payload).unwrap();
        assert_eq!(&f[..6], &[0xFA, 0xFF, 0x36, 0xFF, 0x0B, 0xB8]);
        assert_eq!(f.len(), 3000 + 7);
        let (fr, n) = parse_frame(&f).unwrap();
        assert_eq!(n, f.len());
        assert_eq!(fr.payload, &payload[..]);
        // 255 bytes needs the extended form.
        let f = frame_bytes(0x36, &[0u8; 255]).unwrap();
        assert_eq!(f[3], 0xFF);
        assert_eq!(parse_frame(&f).unwrap().0.payload.len(), 255);
        // An extended length below 255 is not a frame, even with a correct checksum.
        let f = [0xFA, 0xFF, 0x03, 0xFF, 0x00, 0x00, 0xFF];
        assert_eq!(
            parse_frame(&f),
            Err(FrameError::NonCanonicalLength { len: 0 })
        );
        let mut d = FrameDecoder::new();
        d.push(&f);
        d.finish();
        assert!(d.next_frame().is_none());
        assert_eq!(d.stats().bad_headers, 1);
        assert_eq!(d.stats().bytes_skipped, 7);
    }

    #[test]
    fn too_long_rejected_by_decoder() {
        let f = frame_bytes(0x36, &[1u8; 9000]).unwrap();
        let mut d = FrameDecoder::new();
        d.push(&f);
        d.finish();
        assert!(d.next_frame().is_none());
        assert_eq!(d.stats().bad_headers, 1);
        assert_eq!(d.stats().bytes_skipped, f.len() as u64);
        let mut d = FrameDecoder::with_max_payload(9000);
        d.push(&f);
        assert_eq!(d.next_frame().unwrap().payload.len(), 9000);
    }

    #[test]
    fn truncated_at_eof_is_skipped_and_inner_frames_found() {
        // A false header claiming 200 bytes, followed by a real frame and EOF.
        let mut bytes = vec![0xFA, 0xFF, 0x36, 200, 1, 2];
        bytes.extend(frame_bytes(0x10, &[]).unwrap());
        let mut d = FrameDecoder::new();
        d.push(&bytes);
        assert!(d.next_frame().is_none());
        d.finish();
        let f = d.next_frame().unwrap();
        assert_eq!(f.mid, 0x10);
        assert!(d.next_frame().is_none());
        assert_eq!(d.stats().bytes_skipped, 6);
        assert_eq!(d.stats().bytes_consumed, bytes.len() as u64);
    }
}
