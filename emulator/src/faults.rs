//! Serial-line faults of the emulator, without I/O: what is written before an MTData2 frame
//! (a flood of random bytes, a false frame start), what is done to the frame (one byte
//! changed, one byte deleted), and a reference scan that keeps the faults honest.
//!
//! The reference scan is what `docs/xbus.md` asks of a decoder, written out on its own: find
//! `FA`, examine the candidate, take a valid frame whole, else resume one byte after the
//! preamble; a candidate that needs bytes not yet seen waits. The [`Injector`] runs it over
//! everything it puts on the line (continuing from what earlier writes left unresolved) and
//! redraws the content of a fault (its random bytes, position, value) until:
//! - an intact frame is found exactly where it was written, and nothing else is a frame
//!   (a false frame start never passes its checksum by accident, garbage never holds a
//!   frame, a damaged frame never turns into one);
//! - what stays unresolved after the write (the inside of a damaged frame, say) is not a
//!   frame when a frame start (`FA FF`) follows, and is resolved within as many following
//!   bytes as the frame was long; the next write then checks that it does not swallow the
//!   next frame, and if it would, puts a few random bytes in front of it.
//!
//! A damaged frame that cannot meet the rules however its damage is drawn (its payload holds
//! `FA FF` and a length reaching far past it) is sent intact instead, and logged so.
//!
//! So every intact frame reaches a conforming decoder, every damaged one is rejected, and the
//! counts a decoder keeps (bad checksums, bad headers, bytes skipped) are known exactly: they
//! are those of the scan, logged per frame. The faults are still what a real line does to a
//! stream; only the rare draws that would make the damage ambiguous are drawn again (counted
//! as redraws).

use mti_xbus::frame::{BUS_ID, DEFAULT_MAX_PAYLOAD, EXTENDED_LEN, PREAMBLE};
use rand::Rng;
use std::ops::Range;

/// MIDs a false frame start claims: MTData2 most often, then messages a driver acts on.
const FALSE_MIDS: [u8; 8] = [0x36, 0x36, 0x36, 0x36, 0x42, 0x3E, 0x0D, 0x31];
/// Random bytes after the false header, at most (bytes).
const FALSE_EXTRA_MAX: usize = 4;
/// Attempts at drawing a fault's content before giving up (the write then goes as drawn).
const MAX_ATTEMPTS: u32 = 64;

/// Which faults hit one MTData2 frame (drawn per frame from the rates).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameFaults {
    /// Change one byte of the frame (XOR with 1–255).
    pub corrupt: bool,
    /// Delete one byte of the frame.
    pub drop_byte: bool,
    /// Write a false frame start before it.
    pub false_preamble: bool,
    /// Write this many random bytes before it (0: none).
    pub garbage: usize,
}

/// What a conforming decoder makes of some bytes, and what it counted doing so.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Scan {
    /// The valid frames found, as byte ranges.
    pub frames: Vec<Range<usize>>,
    /// Bytes before this index are resolved (part of a frame or skipped); from it on, a
    /// candidate waits for more bytes.
    pub resolved: usize,
    /// Candidates rejected for their checksum.
    pub bad_checksums: u64,
    /// Candidates rejected for an impossible header.
    pub bad_headers: u64,
    /// Bytes skipped (not part of a valid frame), bytes.
    pub skipped: u64,
}

/// How a candidate at the start of a buffer ends.
enum Verdict {
    /// A valid frame of this many bytes.
    Frame(usize),
    /// More bytes are needed.
    Wait,
    /// Not `FA FF`.
    NotPreamble,
    /// Impossible length.
    BadHeader,
    /// Checksum mismatch.
    BadChecksum,
}

/// Judges the candidate at the start of `b` (which starts with `FA`) as `docs/xbus.md` says.
fn judge(b: &[u8]) -> Verdict {
    match b.get(1) {
        None => return Verdict::Wait,
        Some(&BUS_ID) => {}
        Some(_) => return Verdict::NotPreamble,
    }
    let Some(&len) = b.get(3) else {
        return Verdict::Wait;
    };
    let (header, payload) = if len == EXTENDED_LEN {
        match (b.get(4), b.get(5)) {
            (Some(&hi), Some(&lo)) => (6, usize::from(hi) << 8 | usize::from(lo)),
            _ => return Verdict::Wait,
        }
    } else {
        (4, usize::from(len))
    };
    if payload > DEFAULT_MAX_PAYLOAD || (header == 6 && payload < usize::from(EXTENDED_LEN)) {
        return Verdict::BadHeader;
    }
    let total = header + payload + 1;
    let Some(body) = b.get(1..total) else {
        return Verdict::Wait;
    };
    if body.iter().fold(0u8, |s, &x| s.wrapping_add(x)) == 0 {
        Verdict::Frame(total)
    } else {
        Verdict::BadChecksum
    }
}

/// Scans `b` from its start as a conforming decoder would, up to the first candidate that
/// needs more bytes.
pub fn scan(b: &[u8]) -> Scan {
    let mut s = Scan::default();
    let mut i = 0;
    while let Some(&x) = b.get(i) {
        if x != PREAMBLE {
            s.skipped += 1;
            i += 1;
            continue;
        }
        match judge(b.get(i..).unwrap_or_default()) {
            Verdict::Wait => break,
            Verdict::Frame(n) => {
                s.frames.push(i..i + n);
                i += n;
                continue;
            }
            Verdict::NotPreamble => {}
            Verdict::BadHeader => s.bad_headers += 1,
            Verdict::BadChecksum => s.bad_checksums += 1,
        }
        s.skipped += 1;
        i += 1;
    }
    s.resolved = i;
    s
}

/// One write towards the host, ready for the line.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Injected {
    /// The bytes: injected prefix, then the (possibly damaged) frame.
    pub bytes: Vec<u8>,
    /// One byte of the frame was changed (as asked, unless the damage was withdrawn).
    pub corrupted: bool,
    /// One byte of the frame was deleted (likewise).
    pub byte_dropped: bool,
    /// Where the frame starts in `bytes` (the prefix length), bytes.
    pub frame_start: usize,
    /// Random bytes written before the frame (the drawn flood plus any added to settle what
    /// an earlier write left unresolved), bytes.
    pub garbage: usize,
    /// Bytes of the false frame start written before the frame (0: none).
    pub false_preamble: usize,
    /// Of the scan over this write (and what it resolved of earlier ones): candidates
    /// rejected for their checksum.
    pub bad_checksums: u64,
    /// Likewise, candidates rejected for an impossible header.
    pub bad_headers: u64,
    /// Likewise, bytes skipped.
    pub skipped: u64,
    /// Times a fault's content was drawn again.
    pub redraws: u32,
    /// No draw met the rules (the write goes anyway; should not happen).
    pub unsettled: bool,
}

/// Applies the faults to the writes of one connection and tracks what a conforming decoder
/// on the host side has left unresolved.
#[derive(Debug, Clone, Default)]
pub struct Injector {
    tail: Vec<u8>,
}

impl Injector {
    /// A fresh line (the host's decoder holds nothing).
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the stream: a new connection, a new decoder on the host side.
    pub fn reset(&mut self) {
        self.tail.clear();
    }

    /// Bytes written earlier that a decoder still holds unresolved.
    pub fn unresolved(&self) -> usize {
        self.tail.len()
    }

    /// The write for one MTData2 `frame` with `faults` applied.
    pub fn frame(&mut self, frame: &[u8], faults: FrameFaults, rng: &mut impl Rng) -> Injected {
        let mut out = Injected::default();
        for attempt in 0..MAX_ATTEMPTS {
            // A damaged frame whose inside holds a candidate that claims far beyond it (an
            // `FA FF` in its payload) cannot be settled by drawing again: after half the
            // attempts the damage is withdrawn and the frame goes intact.
            let damage = attempt < MAX_ATTEMPTS / 2;
            let corrupt = faults.corrupt && damage;
            let drop_byte = faults.drop_byte && damage;
            let intact = !corrupt && !drop_byte;
            let mut bytes = Vec::with_capacity(frame.len() + faults.garbage + 16);
            // From the second attempt on, a few more random bytes in front change what an
            // earlier unresolved candidate runs into.
            let settle = if attempt == 0 {
                0
            } else {
                rng.random_range(1..=4 * attempt as usize)
            };
            let garbage = settle + faults.garbage;
            bytes.extend((0..garbage).map(|_| rng.random::<u8>()));
            let mut damaged = frame.to_vec();
            if corrupt && !damaged.is_empty() {
                let i = rng.random_range(0..damaged.len());
                let x: u8 = rng.random_range(1..=255);
                if let Some(b) = damaged.get_mut(i) {
                    *b ^= x;
                }
            }
            if drop_byte && !damaged.is_empty() {
                let i = rng.random_range(0..damaged.len());
                damaged.remove(i);
            }
            let mut false_len = 0;
            if faults.false_preamble {
                let start = bytes.len();
                false_frame_start(&mut bytes, damaged.len(), rng);
                false_len = bytes.len() - start;
            }
            let frame_start = bytes.len();
            bytes.extend_from_slice(&damaged);
            let expect = intact.then(|| frame_start..frame_start + damaged.len());
            let ok = self.settles(&bytes, expect, frame.len());
            out = Injected {
                frame_start,
                corrupted: corrupt,
                byte_dropped: drop_byte,
                garbage,
                false_preamble: false_len,
                redraws: attempt,
                unsettled: ok.is_none(),
                ..Injected::default()
            };
            if let Some(s) = ok {
                out.bytes = bytes;
                self.commit(&mut out, &s);
                return out;
            }
            out.bytes = bytes;
        }
        // Nothing met the rules: send the last draw and let the counts be what they are.
        let mut known = std::mem::take(&mut self.tail);
        known.extend_from_slice(&out.bytes);
        let s = scan(&known);
        self.tail = known.get(s.resolved..).unwrap_or_default().to_vec();
        out.bad_checksums = s.bad_checksums;
        out.bad_headers = s.bad_headers;
        out.skipped = s.skipped;
        out
    }

    /// The write for a message that is not MTData2 (replies): never damaged, but preceded by
    /// random bytes if what an earlier write left unresolved would otherwise swallow it.
    /// `unsettled` is never set: a reply is only sent while the host sets the device up, when
    /// the host's decoder may have started anywhere and a lost reply is asked for again.
    pub fn message(&mut self, msg: &[u8], rng: &mut impl Rng) -> Injected {
        let mut out = self.frame(msg, FrameFaults::default(), rng);
        out.unsettled = false;
        out
    }

    /// Whether `bytes` written now behave: the frames found are exactly `expect`, and what
    /// stays unresolved is no frame when `FA FF` follows and is resolved within `reach` more
    /// bytes. Returns the scan if so.
    fn settles(&self, bytes: &[u8], expect: Option<Range<usize>>, reach: usize) -> Option<Scan> {
        let mut known = self.tail.clone();
        known.extend_from_slice(bytes);
        let s = scan(&known);
        let off = self.tail.len();
        let want: Vec<Range<usize>> = expect
            .into_iter()
            .map(|r| r.start + off..r.end + off)
            .collect();
        if s.frames != want {
            return None;
        }
        let rest = known.get(s.resolved..).unwrap_or_default();
        if !rest.is_empty() {
            let mut probe = rest.to_vec();
            probe.extend_from_slice(&[PREAMBLE, BUS_ID]);
            if !scan(&probe).frames.is_empty() {
                return None;
            }
            probe.resize(rest.len() + reach.max(2), 0);
            if scan(&probe).resolved < rest.len() {
                return None;
            }
        }
        Some(s)
    }

    fn commit(&mut self, out: &mut Injected, s: &Scan) {
        let mut known = std::mem::take(&mut self.tail);
        known.extend_from_slice(&out.bytes);
        self.tail = known.get(s.resolved..).unwrap_or_default().to_vec();
        out.bad_checksums = s.bad_checksums;
        out.bad_headers = s.bad_headers;
        out.skipped = s.skipped;
    }
}

/// Appends `FA FF MID LEN` and 0–4 random bytes whose claimed frame (`LEN` payload bytes and
/// a checksum) ends inside the `frame_len` bytes that follow: a decoder that trusted it would
/// swallow the real frame's start. One in four uses the extended form `FA FF MID FF 00 LEN`
/// with the same reach: a length under 255 there is an impossible header.
fn false_frame_start(out: &mut Vec<u8>, frame_len: usize, rng: &mut impl Rng) {
    let extra = rng.random_range(0..=FALSE_EXTRA_MAX);
    let mid = FALSE_MIDS[rng.random_range(0..FALSE_MIDS.len())];
    // The claimed frame is 1 + header + len bytes from the preamble on (the header after the
    // preamble is 3 or 5 bytes), the fragment 1 + header + extra: it reaches 1 + len − extra
    // bytes into what follows, which must be 1 … frame_len − 1.
    let hi = (extra + frame_len.max(2) - 2).min(usize::from(EXTENDED_LEN) - 1);
    let len = rng.random_range(extra.min(hi)..=hi) as u8;
    if rng.random_bool(0.25) {
        out.extend_from_slice(&[PREAMBLE, BUS_ID, mid, EXTENDED_LEN, 0, len]);
    } else {
        out.extend_from_slice(&[PREAMBLE, BUS_ID, mid, len]);
    }
    out.extend((0..extra).map(|_| rng.random::<u8>()));
}

#[cfg(test)]
mod tests {
    use super::*;
    use mti_xbus::{FrameDecoder, frame_bytes};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn scan_matches_the_spec_on_a_false_start() {
        let real = frame_bytes(0x36, &[1, 2, 3, 4, 5, 6]).unwrap();
        // FA FF 36 04 claims 9 bytes: 4 of its own, 5 of the real frame.
        let mut b = vec![0x00, PREAMBLE, BUS_ID, 0x36, 0x04];
        b.extend_from_slice(&real);
        let s = scan(&b);
        assert_eq!(s.frames, vec![5..5 + real.len()]);
        assert_eq!((s.bad_checksums, s.skipped), (1, 5));
        assert_eq!(s.resolved, b.len());
        // a lone FA at the end waits
        let s = scan(&[0x01, PREAMBLE]);
        assert_eq!((s.resolved, s.skipped), (1, 1));
    }

    /// The injector's promises, checked against the driver's own decoder over many frames:
    /// every intact frame comes out, nothing else does, and the counters equal the logged
    /// ones.
    #[test]
    fn every_intact_frame_survives_and_counts_are_exact() {
        for seed in 11..14 {
            survives_with_seed(seed);
        }
    }

    fn survives_with_seed(seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut inj = Injector::new();
        let mut dec = FrameDecoder::new();
        let (mut want, mut got) = (Vec::new(), Vec::new());
        let (mut bad, mut hdr, mut skipped, mut redraws, mut withdrawn) = (0, 0, 0, 0, 0);
        for k in 0..20_000u32 {
            let payload: Vec<u8> = (0..60).map(|_| rng.random()).collect();
            let mut p = k.to_be_bytes().to_vec();
            p.extend_from_slice(&payload);
            let frame = frame_bytes(0x36, &p).unwrap();
            let faults = FrameFaults {
                corrupt: rng.random_bool(0.1),
                drop_byte: rng.random_bool(0.1),
                false_preamble: rng.random_bool(0.2),
                garbage: if rng.random_bool(0.2) {
                    rng.random_range(1..=300)
                } else {
                    0
                },
            };
            let w = inj.frame(&frame, faults, &mut rng);
            assert!(
                !w.unsettled,
                "{k} {faults:?} tail {:?} bytes {:02x?}",
                inj.tail, w.bytes
            );
            if !w.corrupted && !w.byte_dropped {
                want.push(k);
            }
            withdrawn += u32::from(
                (faults.corrupt && !w.corrupted) || (faults.drop_byte && !w.byte_dropped),
            );
            bad += w.bad_checksums;
            hdr += w.bad_headers;
            redraws += w.redraws;
            skipped += w.skipped;
            // arbitrary splits
            let cut = rng.random_range(0..=w.bytes.len());
            for part in [&w.bytes[..cut], &w.bytes[cut..]] {
                dec.push(part);
                while let Some(f) = dec.next_frame() {
                    let id = u32::from_be_bytes(f.payload[..4].try_into().unwrap());
                    got.push(id);
                }
            }
        }
        assert_eq!(got, want);
        let st = dec.stats();
        assert_eq!(st.bad_checksums, bad);
        assert_eq!(st.bad_headers, hdr);
        assert_eq!(st.bytes_skipped, skipped);
        assert!(bad > 3_000 && hdr > 500, "{bad} {hdr}");
        // the rules rarely bite: the faults stay what was drawn
        assert!(
            redraws < 1_000 && withdrawn < 20,
            "{redraws} redraws, {withdrawn} withdrawn"
        );
        eprintln!(
            "{bad} bad checksums, {hdr} bad headers, {skipped} skipped, {redraws} redraws, \
             {withdrawn} damages withdrawn"
        );
    }
}
