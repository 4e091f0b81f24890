//! Xbus decoding throughput on a typical MTData2 stream (PacketCounter, SampleTimeFine,
//! Acceleration, RateOfTurn, MagneticField in float32: 62 bytes per frame), against a plain
//! byte-sum pass over the same buffer as a memory-bandwidth baseline.
//!
//! `cargo bench -p mti-driver --bench xbus_decode`

use std::hint::black_box;
use std::time::{Duration, Instant};

use mti_driver::xbus::typical::{TYPICAL_FRAME_BYTES, typical_stream};
use mti_driver::xbus::{FrameDecoder, MtData2};

const FRAMES: usize = 250_000;
const CHUNK: usize = 4096;
const RUNS: usize = 15;

fn stream() -> Vec<u8> {
    let out = typical_stream(FRAMES).expect("the typical stream encodes");
    assert_eq!(out.len(), FRAMES * TYPICAL_FRAME_BYTES);
    out
}

/// Best time of `RUNS` runs of `f`.
fn best(mut f: impl FnMut() -> u64) -> (Duration, u64) {
    let mut best = Duration::MAX;
    let mut check = 0;
    for _ in 0..RUNS {
        let t = Instant::now();
        check = black_box(f());
        best = best.min(t.elapsed());
    }
    (best, check)
}

fn report(name: &str, bytes: usize, (d, check): (Duration, u64), baseline: Option<Duration>) {
    let mbs = bytes as f64 / d.as_secs_f64() / 1e6;
    let ratio = baseline.map_or(String::new(), |b| {
        format!(
            "  ({:.2}× the baseline time)",
            d.as_secs_f64() / b.as_secs_f64()
        )
    });
    println!(
        "{name:<44} {mbs:>9.1} MB/s  {:>7.1} ns/frame{ratio}  [check {check}]",
        d.as_secs_f64() * 1e9 / FRAMES as f64
    );
}

fn main() {
    let buf = stream();
    let n = buf.len();
    println!(
        "size_of::<MtData2>() = {} bytes",
        std::mem::size_of::<MtData2>()
    );
    println!(
        "{} frames × 62 bytes = {:.1} MB, pushed in {CHUNK}-byte chunks, best of {RUNS}",
        FRAMES,
        n as f64 / 1e6
    );

    let baseline = best(|| {
        let s = buf.iter().fold(0u8, |a, &b| a.wrapping_add(black_box(b)));
        u64::from(s)
    });
    // The same sum without the per-byte black_box, as the compiler vectorises it.
    let vector_sum = best(|| u64::from(mti_driver::xbus::frame::byte_sum(black_box(&buf))));
    report("baseline: byte-sum pass (scalar)", n, baseline, None);
    report("baseline: byte-sum pass (vectorised)", n, vector_sum, None);

    let frames_only = best(|| {
        let mut d = FrameDecoder::new();
        let mut acc = 0u64;
        for chunk in buf.chunks(CHUNK) {
            d.push(chunk);
            while let Some(f) = d.next_frame() {
                acc += u64::from(f.mid) + f.payload.len() as u64;
            }
        }
        assert_eq!(d.stats().frames, FRAMES as u64);
        acc
    });
    report("framing (FrameDecoder)", n, frames_only, Some(baseline.0));

    let full = best(|| {
        let mut d = FrameDecoder::new();
        let mut acc = 0u64;
        for chunk in buf.chunks(CHUNK) {
            d.push(chunk);
            while let Some(f) = d.next_frame() {
                let m = MtData2::decode(black_box(f.payload)).expect("valid");
                acc = acc.wrapping_add(u64::from(m.packet_counter.unwrap_or(0)));
                black_box(&m);
            }
        }
        acc
    });
    report("framing + MtData2::decode", n, full, Some(baseline.0));

    let mut reused = MtData2::default();
    let into = best(|| {
        let mut d = FrameDecoder::new();
        let mut acc = 0u64;
        for chunk in buf.chunks(CHUNK) {
            d.push(chunk);
            while let Some(f) = d.next_frame() {
                reused.decode_into(black_box(f.payload)).expect("valid");
                acc = acc.wrapping_add(u64::from(reused.packet_counter.unwrap_or(0)));
                black_box(&reused);
            }
        }
        acc
    });
    report(
        "framing + MtData2::decode_into (reused)",
        n,
        into,
        Some(baseline.0),
    );

    let typed = best(|| {
        let mut d = FrameDecoder::new();
        let mut acc = 0u64;
        for chunk in buf.chunks(CHUNK) {
            d.push(chunk);
            while let Some(f) = d.next_frame() {
                let m = mti_driver::xbus::Message::from_frame(&f).expect("valid");
                acc += u64::from(m.mid());
                black_box(&m);
            }
        }
        acc
    });
    report("framing + Message::from_frame", n, typed, Some(baseline.0));

    let mut out = Vec::with_capacity(n * 6);
    let json = best(|| {
        out.clear();
        let s = mti_driver::xbus::decode_to_json(&buf[..], &mut out).expect("io");
        s.frames
    });
    report(
        "decode_to_json (the decode tool)",
        n,
        json,
        Some(baseline.0),
    );
}
