//! Arbitrary bytes through the streaming frame decoder, split at fuzzer-chosen points.
//! Checks: no panic; the same frames whatever the chunking; every byte accounted for; the
//! frames equal those of the plain resync rule (a valid frame is taken whole, anything else
//! advances one byte); each frame re-encodes to its own bytes; typed decoding and the JSON
//! tool never panic.

#![no_main]

use libfuzzer_sys::fuzz_target;
use mti_driver_fuzz::xbus::{
    DEFAULT_MAX_PAYLOAD, FrameDecoder, Message, frame::wire_len, frame_bytes, parse_frame,
    write_frame_json,
};

fn decode(bytes: &[u8], chunk_sizes: &[u8]) -> Vec<(u8, Vec<u8>)> {
    let mut d = FrameDecoder::new();
    let mut out = Vec::new();
    let mut rest = bytes;
    let mut i = 0usize;
    while !rest.is_empty() {
        let n = match chunk_sizes.get(i % chunk_sizes.len().max(1)) {
            Some(&c) => usize::from(c).clamp(1, rest.len()),
            None => rest.len(),
        };
        let (a, b) = rest.split_at(n);
        d.push(a);
        while let Some(f) = d.next_frame() {
            out.push((f.mid, f.payload.to_vec()));
        }
        rest = b;
        i += 1;
    }
    d.finish();
    while let Some(f) = d.next_frame() {
        out.push((f.mid, f.payload.to_vec()));
    }
    let s = d.stats();
    assert_eq!(d.buffered(), 0);
    assert_eq!(s.bytes_consumed, bytes.len() as u64);
    let framed: u64 = out.iter().map(|(_, p)| wire_len(p.len()) as u64).sum();
    assert_eq!(s.bytes_skipped + framed, bytes.len() as u64);
    assert_eq!(s.frames, out.len() as u64);
    out
}

fn oracle(bytes: &[u8]) -> Vec<(u8, Vec<u8>)> {
    let mut out = Vec::new();
    let mut i = 0;
    while let Some(rest) = bytes.get(i..).filter(|r| !r.is_empty()) {
        match parse_frame(rest) {
            Ok((f, n)) if f.payload.len() <= DEFAULT_MAX_PAYLOAD => {
                out.push((f.mid, f.payload.to_vec()));
                i += n;
            }
            _ => i += 1,
        }
    }
    out
}

fuzz_target!(|data: &[u8]| {
    // First byte: how many chunk-size bytes follow; the rest is the stream.
    let Some((&k, rest)) = data.split_first() else {
        return;
    };
    let k = usize::from(k % 16).min(rest.len());
    let (chunks, stream) = rest.split_at(k);
    let whole = decode(stream, &[]);
    let split = decode(stream, chunks);
    assert_eq!(whole, split);
    let bytewise = decode(stream, &[1]);
    assert_eq!(whole, bytewise);
    if stream.len() <= 4096 {
        assert_eq!(whole, oracle(stream));
    }
    let mut json = Vec::new();
    for (mid, payload) in &whole {
        let f = frame_bytes(*mid, payload).expect("a decoded frame re-encodes");
        let (g, n) = parse_frame(&f).expect("re-encoded frame parses");
        assert_eq!((g.mid, g.payload, n), (*mid, &payload[..], f.len()));
        if let Ok(m) = Message::decode(*mid, payload) {
            assert_eq!(m.mid(), *mid);
            let _ = m.to_frame();
        }
        json.clear();
        write_frame_json(&g, &mut json).expect("write to Vec");
        let _: serde_json::Value = serde_json::from_slice(&json).expect("valid JSON");
    }
});
