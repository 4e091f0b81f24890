//! Arbitrary bytes as an MTData2 payload. Checks: no panic; the packet iterator and the
//! struct decoder agree on success; a decoded payload re-encodes (same XDIs, order and
//! precisions) to the same bytes when no type repeats; the JSON line is valid JSON.

#![no_main]

use std::collections::BTreeSet;

use libfuzzer_sys::fuzz_target;
use mti_driver_fuzz::xbus::{Frame, Message, MtData2, mid, packets, write_frame_json};

fuzz_target!(|payload: &[u8]| {
    let decoded = MtData2::decode(payload);
    let mut xdis = Vec::new();
    let mut iter_ok = true;
    for p in packets(payload) {
        match p {
            Ok(p) => {
                if p.value().is_err() {
                    iter_ok = false;
                }
                xdis.push(p.xdi);
            }
            Err(_) => {
                iter_ok = false;
                break;
            }
        }
    }
    assert_eq!(decoded.is_ok(), iter_ok);
    let mut reused = MtData2::default();
    assert_eq!(reused.decode_into(payload).is_ok(), iter_ok);

    if let Ok(m) = &decoded {
        assert_eq!(format!("{m:?}"), format!("{reused:?}"));
        // Re-encode with the same outputs: exact when no type repeats (the struct keeps the
        // last of each) and no float32 signalling NaN is quietened on the way through f64.
        let mut kinds = BTreeSet::new();
        let unique = xdis.iter().all(|x| {
            kinds.insert(
                x.data_type()
                    .map_or(u32::from(x.0) | 1 << 16, |t| t.base_xdi().into()),
            )
        });
        if unique {
            let mut again = Vec::new();
            m.encode(&xdis, &mut again)
                .expect("decoded values re-encode");
            assert_eq!(again.len(), payload.len());
            let m2 = MtData2::decode(&again).expect("re-encoded payload decodes");
            assert_eq!(format!("{m:?}"), format!("{m2:?}"));
            if !format!("{m:?}").contains("NaN") {
                assert_eq!(again, payload);
            }
        }
        let msg = Message::MtData2(m.clone());
        let _ = msg.to_frame();
    }
    let mut json = Vec::new();
    write_frame_json(
        &Frame {
            mid: mid::MT_DATA2,
            payload,
        },
        &mut json,
    )
    .expect("write to Vec");
    let _: serde_json::Value = serde_json::from_slice(&json).expect("valid JSON");
});
