//! Property tests of the Xbus codec: round trips of every message type and every MTData2
//! precision, streaming with arbitrary chunking, resynchronisation after false preambles and
//! garbage, and no panics on arbitrary input.

use std::collections::BTreeMap;

use mti_driver::xbus::{
    BaudCode, Configuration, ConfiguredDevice, CoordSys, DataType, DeviceId, ErrorCode,
    FirmwareRev, FrameDecoder, Message, MtData2, MtData2Error, OutputSetting, PacketValue,
    Precision, RawPacket, UtcTime, Xdi, encode_mtdata2, frame_bytes, mid, parse_frame,
};
use proptest::collection::vec;
use proptest::prelude::*;

// ---------------------------------------------------------------- helpers

/// Decodes `bytes` pushed in chunks of the given sizes (cycled), then finishes.
fn decode_chunked(bytes: &[u8], chunks: &[usize]) -> (Vec<(u8, Vec<u8>)>, u64, u64) {
    let mut d = FrameDecoder::new();
    let mut out = Vec::new();
    let mut rest = bytes;
    let mut i = 0;
    while !rest.is_empty() {
        let n = chunks
            .get(i % chunks.len().max(1))
            .copied()
            .unwrap_or(rest.len())
            .clamp(1, rest.len());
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
    assert_eq!(s.bytes_consumed, bytes.len() as u64, "every byte consumed");
    let framed: u64 = out
        .iter()
        .map(|(_, p)| mti_driver::xbus::frame::wire_len(p.len()) as u64)
        .sum();
    assert_eq!(
        s.bytes_skipped + framed,
        bytes.len() as u64,
        "skipped + framed = all"
    );
    assert_eq!(s.frames, out.len() as u64);
    (out, s.bad_checksums, s.bytes_skipped)
}

/// The resync rule of docs/xbus.md, written as plainly as possible: at each position, a
/// valid frame is taken whole, anything else advances one byte.
fn oracle(bytes: &[u8]) -> Vec<(u8, Vec<u8>)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        match parse_frame(&bytes[i..]) {
            Ok((f, n)) if f.payload.len() <= mti_driver::xbus::DEFAULT_MAX_PAYLOAD => {
                out.push((f.mid, f.payload.to_vec()));
                i += n;
            }
            _ => i += 1,
        }
    }
    out
}

/// No position inside the injected ranges starts a valid frame (so nothing injected can
/// swallow a good frame).
fn injected_never_valid(bytes: &[u8], injected: &[(usize, usize)]) -> bool {
    injected.iter().all(|&(a, b)| {
        (a..b).all(|p| match parse_frame(&bytes[p..]) {
            Ok((f, _)) => f.payload.len() > mti_driver::xbus::DEFAULT_MAX_PAYLOAD,
            Err(_) => true,
        })
    })
}

// ---------------------------------------------------------------- strategies

fn frame_strategy() -> impl Strategy<Value = (u8, Vec<u8>)> {
    (
        any::<u8>(),
        prop_oneof![
            4 => vec(any::<u8>(), 0..80),
            1 => vec(any::<u8>(), 250..700), // around and above the extended-length threshold
        ],
    )
}

fn coord_strategy() -> impl Strategy<Value = CoordSys> {
    prop_oneof![
        Just(CoordSys::Enu),
        Just(CoordSys::Ned),
        Just(CoordSys::Nwu),
        Just(CoordSys::Reserved)
    ]
}

fn precision_strategy() -> impl Strategy<Value = Precision> {
    prop_oneof![
        Just(Precision::Float32),
        Just(Precision::Fp1220),
        Just(Precision::Fp1632),
        Just(Precision::Float64)
    ]
}

/// A value exactly representable in `p`.
fn exact_value(p: Precision) -> BoxedStrategy<f64> {
    match p {
        Precision::Float32 => any::<f32>()
            .prop_filter("finite", |v| v.is_finite())
            .prop_map(f64::from)
            .boxed(),
        Precision::Fp1220 => any::<i32>()
            .prop_map(|r| f64::from(r) / 1_048_576.0)
            .boxed(),
        Precision::Fp1632 => (-(1i64 << 47)..(1i64 << 47))
            .prop_map(|r| r as f64 / 4_294_967_296.0)
            .boxed(),
        Precision::Float64 => any::<f64>()
            .prop_filter("finite", |v| v.is_finite())
            .boxed(),
    }
}

fn utc_strategy() -> impl Strategy<Value = UtcTime> {
    (any::<u32>(), any::<u16>(), any::<[u8; 6]>()).prop_map(
        |(ns, year, [month, day, hour, minute, second, flags])| UtcTime {
            ns,
            year,
            month,
            day,
            hour,
            minute,
            second,
            flags,
        },
    )
}

fn f32s<const N: usize>() -> impl Strategy<Value = [f64; N]> {
    proptest::array::uniform::<_, N>(
        any::<f32>()
            .prop_filter("finite", |v| v.is_finite())
            .prop_map(f64::from),
    )
}

fn unknown_xdi() -> impl Strategy<Value = u16> {
    (0x5000u16..0x7FFF).prop_filter("unknown type", |x| Xdi(*x).data_type().is_none())
}

/// An MtData2 whose float values are float32-exact (how `Message::MtData2` encodes).
fn mtdata2_strategy() -> impl Strategy<Value = MtData2> {
    (
        (
            proptest::option::of(any::<u16>()),
            proptest::option::of(any::<u32>()),
            proptest::option::of(any::<u32>()),
            proptest::option::of(utc_strategy()),
            proptest::option::of(f32s::<4>()),
            proptest::option::of(f32s::<9>()),
            proptest::option::of(f32s::<3>()),
            coord_strategy(),
        ),
        (
            proptest::option::of(f32s::<3>()),
            proptest::option::of(f32s::<3>()),
            proptest::option::of(f32s::<3>()),
            proptest::option::of(f32s::<3>()),
            proptest::option::of(f32s::<3>()),
            proptest::option::of(f32s::<3>()),
            proptest::option::of(f32s::<4>()),
            proptest::option::of(f32s::<3>()),
        ),
        (
            proptest::option::of(f32s::<1>()),
            proptest::option::of(any::<u32>()),
            proptest::option::of(f32s::<3>()),
            coord_strategy(),
            proptest::option::of(any::<u8>()),
            proptest::option::of(any::<u32>()),
            proptest::collection::btree_map(unknown_xdi(), vec(any::<u8>(), 0..20), 0..3),
        ),
    )
        .prop_map(|(a, b, c)| {
            let (pc, stf, stc, utc, quat, rot, euler, ocoord) = a;
            let (acc, facc, acchr, dv, gyr, gyrhr, dq, mag) = b;
            let (temp, baro, vel, vcoord, sb, sw, unknown) = c;
            let has_orientation = quat.is_some() || rot.is_some() || euler.is_some();
            MtData2 {
                packet_counter: pc,
                sample_time_fine: stf,
                sample_time_coarse: stc,
                utc_time: utc,
                quaternion: quat,
                rotation_matrix: rot,
                euler_angles: euler,
                orientation_coord: has_orientation.then_some(ocoord),
                acceleration: acc,
                free_acceleration: facc,
                acceleration_hr: acchr,
                delta_v: dv,
                rate_of_turn: gyr,
                rate_of_turn_hr: gyrhr,
                delta_q: dq,
                magnetic_field: mag,
                temperature: temp.map(|[t]| t),
                baro_pressure: baro,
                velocity_coord: vel.is_some().then_some(vcoord),
                velocity_xyz: vel,
                status_byte: sb,
                status_word: sw,
                unknown: unknown
                    .into_iter()
                    .map(|(x, data)| RawPacket { xdi: Xdi(x), data })
                    .collect(),
            }
        })
}

fn output_list(min: usize) -> impl Strategy<Value = Vec<OutputSetting>> {
    vec(
        (any::<u16>(), any::<u16>()).prop_map(|(x, rate)| OutputSetting { xdi: Xdi(x), rate }),
        min..=32,
    )
}

fn configuration_strategy() -> impl Strategy<Value = Configuration> {
    (
        (
            any::<u32>(),
            any::<u16>(),
            any::<u16>(),
            any::<u16>(),
            any::<u16>(),
            any::<u32>(),
        ),
        (any::<[u8; 8]>(), any::<[u8; 8]>(), vec(any::<u8>(), 64)),
        vec(
            (
                any::<u32>(),
                any::<u16>(),
                any::<u16>(),
                any::<u32>(),
                any::<[u8; 8]>(),
            ),
            1..3,
        ),
    )
        .prop_map(
            |((m, sp, sk, sm, ss, so), (date, time, res), devs)| Configuration {
                master_device_id: DeviceId(m),
                sampling_period: sp,
                output_skip_factor: sk,
                sync_in_mode: sm,
                sync_in_skip_factor: ss,
                sync_in_offset: so,
                date,
                time,
                reserved: res.try_into().unwrap(),
                devices: devs
                    .into_iter()
                    .map(|(id, dl, om, os, r)| ConfiguredDevice {
                        device_id: DeviceId(id),
                        data_length: dl,
                        output_mode: om,
                        output_settings: os,
                        reserved: r,
                    })
                    .collect(),
            },
        )
}

fn message_strategy() -> impl Strategy<Value = Message> {
    prop_oneof![
        Just(Message::ReqDid),
        any::<u32>().prop_map(|x| Message::DeviceId(DeviceId(x))),
        Just(Message::ReqProductCode),
        "[A-Za-z0-9-]{0,20}".prop_map(Message::ProductCode),
        Just(Message::ReqFwRev),
        (any::<[u8; 3]>(), proptest::option::of(any::<(u32, u32)>())).prop_map(
            |([major, minor, revision], build)| Message::FirmwareRev(FirmwareRev {
                major,
                minor,
                revision,
                build
            })
        ),
        Just(Message::GoToConfig),
        Just(Message::GoToConfigAck),
        Just(Message::GoToMeasurement),
        Just(Message::GoToMeasurementAck),
        Just(Message::Reset),
        Just(Message::ResetAck),
        Just(Message::WakeUp),
        Just(Message::WakeUpAck),
        Just(Message::ReqBaudrate),
        any::<u8>().prop_map(|c| Message::SetBaudrate(BaudCode(c))),
        proptest::option::of(any::<u8>()).prop_map(|c| Message::BaudrateAck(c.map(BaudCode))),
        Just(Message::ReqOutputConfiguration),
        output_list(1).prop_map(Message::SetOutputConfiguration),
        output_list(0).prop_map(Message::OutputConfiguration),
        Just(Message::ReqConfiguration),
        configuration_strategy().prop_map(Message::Configuration),
        (any::<u8>(), vec(any::<u8>(), 0..5)).prop_map(|(c, detail)| Message::Error {
            code: ErrorCode(c),
            detail
        }),
        mtdata2_strategy().prop_map(Message::MtData2),
        (any::<u8>(), vec(any::<u8>(), 0..40))
            .prop_filter("unknown MID", |(m, _)| mti_driver::xbus::mid_name(*m)
                .is_none())
            .prop_map(|(mid, payload)| Message::Unknown { mid, payload }),
    ]
}

/// A list of (xdi, values) for float types in arbitrary precisions and coordinates.
fn float_packets() -> impl Strategy<Value = Vec<(Xdi, Vec<f64>)>> {
    let float_types: Vec<DataType> = DataType::ALL.into_iter().filter(|t| t.is_float()).collect();
    vec(
        (
            proptest::sample::select(float_types),
            precision_strategy(),
            coord_strategy(),
        )
            .prop_flat_map(|(t, p, c)| {
                let n = match t.layout() {
                    mti_driver::xbus::mtdata2::Layout::Floats(n) => n,
                    _ => unreachable!(),
                };
                (Just(Xdi::new(t, p, c)), vec(exact_value(p), n))
            }),
        1..8,
    )
}

// ---------------------------------------------------------------- properties

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn frame_round_trip((m, payload) in frame_strategy()) {
        let bytes = frame_bytes(m, &payload).unwrap();
        prop_assert_eq!(bytes[0], 0xFA);
        prop_assert_eq!(bytes.iter().skip(1).fold(0u8, |a, &b| a.wrapping_add(b)), 0);
        prop_assert_eq!(bytes[3] == 0xFF, payload.len() >= 255);
        let (f, n) = parse_frame(&bytes).unwrap();
        prop_assert_eq!(n, bytes.len());
        prop_assert_eq!(f.mid, m);
        prop_assert_eq!(f.payload, &payload[..]);
        let (frames, bad, skipped) = decode_chunked(&bytes, &[bytes.len()]);
        prop_assert_eq!(frames, vec![(m, payload)]);
        prop_assert_eq!((bad, skipped), (0, 0));
    }

    #[test]
    fn any_corrupted_byte_is_detected((m, payload) in frame_strategy(), at in any::<prop::sample::Index>(), flip in 1u8..=255) {
        let mut bytes = frame_bytes(m, &payload).unwrap();
        // Corrupt one byte after the preamble (a changed length may still frame validly only
        // if the checksum happens to match; the sum check catches every single-byte change
        // of the bytes it covers).
        let i = 1 + at.index(bytes.len() - 1);
        bytes[i] = bytes[i].wrapping_add(flip);
        let ok = matches!(parse_frame(&bytes), Ok((f, n)) if n == bytes.len() && f.payload == &payload[..] && f.mid == m);
        prop_assert!(!ok);
    }

    #[test]
    fn message_round_trip(msg in message_strategy()) {
        let bytes = msg.to_frame().unwrap();
        let (f, n) = parse_frame(&bytes).unwrap();
        prop_assert_eq!(n, bytes.len());
        prop_assert_eq!(f.mid, msg.mid());
        let back = Message::from_frame(&f).unwrap();
        prop_assert_eq!(&back, &msg);
        // And encoding is deterministic.
        prop_assert_eq!(back.to_frame().unwrap(), bytes);
    }

    #[test]
    fn mtdata2_every_precision_round_trip(pkts in float_packets()) {
        let list: Vec<(Xdi, PacketValue<'_>)> =
            pkts.iter().map(|(x, v)| (*x, PacketValue::Floats(v))).collect();
        let mut payload = Vec::new();
        encode_mtdata2(&list, &mut payload).unwrap();
        let expected_len: usize = pkts.iter().map(|(x, _)| 3 + x.expected_size().unwrap()).sum();
        prop_assert_eq!(payload.len(), expected_len);
        // Packet by packet, the decoded values are exactly the encoded ones.
        for (p, (xdi, vals)) in mti_driver::xbus::packets(&payload).zip(&pkts) {
            let p = p.unwrap();
            prop_assert_eq!(p.xdi, *xdi);
            match p.value().unwrap() {
                Some(mti_driver::xbus::Value::Floats(f)) => prop_assert_eq!(f.as_slice(), &vals[..]),
                other => prop_assert!(false, "unexpected {:?}", other),
            }
        }
        // The struct holds the last packet of each type; re-encoding it with the same XDIs
        // (deduplicated, keeping the last) reproduces those packets.
        let m = MtData2::decode(&payload).unwrap();
        let mut last: BTreeMap<DataType, (Xdi, &Vec<f64>)> = BTreeMap::new();
        for (x, v) in &pkts {
            last.insert(x.data_type().unwrap(), (*x, v));
        }
        for (t, (x, v)) in &last {
            match m.value_of(*t) {
                Some(PacketValue::Floats(got)) => prop_assert_eq!(got, &v[..], "{}", x),
                other => prop_assert!(false, "{:?}", other),
            }
        }
        let xdis: Vec<Xdi> = last.values().map(|(x, _)| *x).collect();
        let mut again = Vec::new();
        m.encode(&xdis, &mut again).unwrap();
        let mut want = Vec::new();
        let want_list: Vec<(Xdi, PacketValue<'_>)> =
            last.values().map(|(x, v)| (*x, PacketValue::Floats(v))).collect();
        encode_mtdata2(&want_list, &mut want).unwrap();
        prop_assert_eq!(again, want);
    }

    #[test]
    fn mtdata2_integer_types_round_trip(pc in any::<u16>(), stf in any::<u32>(), stc in any::<u32>(), baro in any::<u32>(), sb in any::<u8>(), sw in any::<u32>(), utc in utc_strategy()) {
        let list = [
            (Xdi::of(DataType::PacketCounter), PacketValue::U16(pc)),
            (Xdi::of(DataType::SampleTimeFine), PacketValue::U32(stf)),
            (Xdi::of(DataType::SampleTimeCoarse), PacketValue::U32(stc)),
            (Xdi::of(DataType::BaroPressure), PacketValue::U32(baro)),
            (Xdi::of(DataType::StatusByte), PacketValue::U8(sb)),
            (Xdi::of(DataType::StatusWord), PacketValue::U32(sw)),
            (Xdi::of(DataType::UtcTime), PacketValue::Utc(utc)),
        ];
        let mut payload = Vec::new();
        encode_mtdata2(&list, &mut payload).unwrap();
        prop_assert_eq!(payload.len(), 7 * 3 + 2 + 4 + 4 + 4 + 1 + 4 + 12);
        let m = MtData2::decode(&payload).unwrap();
        prop_assert_eq!(m.packet_counter, Some(pc));
        prop_assert_eq!(m.sample_time_fine, Some(stf));
        prop_assert_eq!(m.sample_time_coarse, Some(stc));
        prop_assert_eq!(m.baro_pressure, Some(baro));
        prop_assert_eq!(m.status_byte, Some(sb));
        prop_assert_eq!(m.status_word, Some(sw));
        prop_assert_eq!(m.utc_time, Some(utc));
        let xdis: Vec<Xdi> = list.iter().map(|(x, _)| *x).collect();
        let mut again = Vec::new();
        m.encode(&xdis, &mut again).unwrap();
        prop_assert_eq!(again, payload);
    }

    #[test]
    fn mtdata2_truncation_is_an_error(pkts in float_packets(), cut in any::<prop::sample::Index>()) {
        let list: Vec<(Xdi, PacketValue<'_>)> =
            pkts.iter().map(|(x, v)| (*x, PacketValue::Floats(v))).collect();
        let mut payload = Vec::new();
        encode_mtdata2(&list, &mut payload).unwrap();
        let cut = cut.index(payload.len());
        let mut boundaries = vec![0usize];
        for (x, _) in &pkts {
            let last = *boundaries.last().unwrap();
            boundaries.push(last + 3 + x.expected_size().unwrap());
        }
        let r = MtData2::decode(&payload[..cut]);
        if boundaries.contains(&cut) {
            prop_assert!(r.is_ok());
        } else {
            let is_trunc = matches!(
                r,
                Err(MtData2Error::TruncatedHeader { .. } | MtData2Error::TruncatedData { .. })
            );
            prop_assert!(is_trunc, "{:?}", r);
        }
    }

    #[test]
    fn mtdata2_size_mismatch_is_an_error(t in proptest::sample::select(DataType::ALL.to_vec()), p in precision_strategy(), delta in 1usize..6, longer in any::<bool>()) {
        let xdi = Xdi::new(t, p, CoordSys::Enu);
        let right = xdi.expected_size().unwrap();
        let size = if longer { right + delta } else { right.saturating_sub(delta) };
        prop_assume!(size != right);
        let mut payload = Vec::new();
        encode_mtdata2(&[(xdi, PacketValue::Raw(&vec![0u8; size]))], &mut payload).unwrap();
        let r = MtData2::decode(&payload);
        prop_assert_eq!(
            r,
            Err(MtData2Error::SizeMismatch { xdi: xdi.0, name: t.name(), expected: right, actual: size })
        );
    }

    #[test]
    fn split_anywhere_gives_the_same_frames(frames in vec(frame_strategy(), 1..12), chunks in vec(1usize..40, 1..20)) {
        let mut bytes = Vec::new();
        for (m, p) in &frames {
            bytes.extend(frame_bytes(*m, p).unwrap());
        }
        let (whole, _, _) = decode_chunked(&bytes, &[bytes.len()]);
        prop_assert_eq!(&whole, &frames);
        let (split, _, _) = decode_chunked(&bytes, &chunks);
        prop_assert_eq!(&split, &frames);
        let (bytewise, _, _) = decode_chunked(&bytes, &[1]);
        prop_assert_eq!(&bytewise, &frames);
    }

    #[test]
    fn false_preamble_inside_bad_frame_loses_no_good_frame(
        good in vec(frame_strategy(), 1..8),
        bad in vec((any::<u8>(), vec(any::<u8>(), 0..60), vec((any::<prop::sample::Index>(), any::<u8>(), any::<u8>()), 1..4), 1u8..=255), 0..8),
        slots in vec(any::<prop::sample::Index>(), 8),
        chunks in vec(1usize..64, 1..10),
    ) {
        // Bad frames: a payload holding false `FA FF MID LEN` headers, and a wrong checksum.
        let mut bad_frames = Vec::new();
        for (m, mut payload, inner, wrong) in bad {
            for (at, im, ilen) in inner {
                let i = at.index(payload.len() + 1);
                payload.splice(i..i, [0xFA, 0xFF, im, ilen]);
            }
            let mut f = frame_bytes(m, &payload).unwrap();
            let cs = f.len() - 1;
            f[cs] = f[cs].wrapping_add(wrong);
            bad_frames.push(f);
        }
        // Interleave: each bad frame goes before the good frame its slot selects.
        let mut bytes = Vec::new();
        let mut injected = Vec::new();
        for (gi, (m, p)) in good.iter().enumerate() {
            for (bi, b) in bad_frames.iter().enumerate() {
                if slots[bi].index(good.len()) == gi {
                    injected.push((bytes.len(), bytes.len() + b.len()));
                    bytes.extend_from_slice(b);
                }
            }
            bytes.extend(frame_bytes(*m, p).unwrap());
        }
        prop_assume!(injected_never_valid(&bytes, &injected));
        let (frames, bad_cs, _) = decode_chunked(&bytes, &chunks);
        prop_assert_eq!(&frames, &good);
        prop_assert_eq!(&frames, &oracle(&bytes));
        prop_assert!(bad_cs >= bad_frames.len() as u64);
    }

    #[test]
    fn garbage_injection_loses_no_good_frame(
        good in vec(frame_strategy(), 1..8),
        garbage in vec(vec(any::<u8>(), 0..50), 8),
        chunks in vec(1usize..64, 1..10),
    ) {
        let mut bytes = Vec::new();
        let mut injected = Vec::new();
        let mut garbage_len = 0u64;
        for ((m, p), g) in good.iter().zip(&garbage) {
            injected.push((bytes.len(), bytes.len() + g.len()));
            bytes.extend_from_slice(g);
            garbage_len += g.len() as u64;
            bytes.extend(frame_bytes(*m, p).unwrap());
        }
        // Trailing garbage too (at EOF, incomplete candidates are given up).
        injected.push((bytes.len(), bytes.len() + garbage[7].len()));
        bytes.extend_from_slice(&garbage[7]);
        garbage_len += garbage[7].len() as u64;
        prop_assume!(injected_never_valid(&bytes, &injected));
        let (frames, _, skipped) = decode_chunked(&bytes, &chunks);
        prop_assert_eq!(&frames, &good);
        prop_assert_eq!(skipped, garbage_len);
    }

    #[test]
    fn garbage_without_preamble_never_needs_assumptions(
        good in vec(frame_strategy(), 1..8),
        garbage in vec(vec(any::<u8>().prop_filter("no FA", |b| *b != 0xFA), 0..50), 8),
        chunks in vec(1usize..64, 1..10),
    ) {
        let mut bytes = Vec::new();
        for ((m, p), g) in good.iter().zip(&garbage) {
            bytes.extend_from_slice(g);
            bytes.extend(frame_bytes(*m, p).unwrap());
        }
        let (frames, _, _) = decode_chunked(&bytes, &chunks);
        prop_assert_eq!(&frames, &good);
    }

    #[test]
    fn decoder_equals_the_oracle_on_any_bytes(
        parts in vec(prop_oneof![
            frame_strategy().prop_map(|(m, p)| frame_bytes(m, &p).unwrap()),
            vec(any::<u8>(), 0..30),
            Just(vec![0xFA, 0xFF]),
            (any::<u8>(), any::<u8>()).prop_map(|(m, l)| vec![0xFA, 0xFF, m, l]),
        ], 0..16),
        chunks in vec(1usize..64, 1..10),
    ) {
        let bytes: Vec<u8> = parts.concat();
        let (frames, _, _) = decode_chunked(&bytes, &chunks);
        prop_assert_eq!(frames, oracle(&bytes));
    }

    #[test]
    fn arbitrary_payloads_never_panic(m in any::<u8>(), payload in vec(any::<u8>(), 0..300)) {
        let _ = Message::decode(m, &payload);
        let _ = MtData2::decode(&payload);
        for p in mti_driver::xbus::packets(&payload) {
            match p {
                Ok(p) => { let _ = p.value(); }
                Err(_) => break,
            }
        }
        let f = mti_driver::xbus::Frame { mid: m, payload: &payload };
        let v = mti_driver::xbus::frame_to_json(&f);
        prop_assert!(v.get("mid").is_some());
        let _ = parse_frame(&payload);
    }

    #[test]
    fn arbitrary_mtdata2_packet_soup_never_panics(pkts in vec((any::<u16>(), vec(any::<u8>(), 0..40)), 0..10)) {
        let mut payload = Vec::new();
        for (x, d) in &pkts {
            payload.extend_from_slice(&x.to_be_bytes());
            payload.push(d.len() as u8);
            payload.extend_from_slice(d);
        }
        match MtData2::decode(&payload) {
            Ok(m) => {
                // Every unknown XDI is kept, in order.
                let unknown: Vec<u16> = pkts.iter().map(|(x, _)| *x).filter(|x| Xdi(*x).data_type().is_none()).collect();
                prop_assert_eq!(m.unknown.iter().map(|p| p.xdi.0).collect::<Vec<_>>(), unknown);
            }
            Err(e) => { let is_size = matches!(e, MtData2Error::SizeMismatch { .. }); prop_assert!(is_size); }
        }
    }
}

// ---------------------------------------------------------------- fixed vectors

#[test]
fn fp1632_wire_order() {
    // 1.5 = 0x0001_8000_0000: fraction 0x8000_0000 first, then integer 0x0001.
    let xdi = Xdi::new(DataType::Temperature, Precision::Fp1632, CoordSys::Enu);
    assert_eq!(xdi, Xdi(0x0812));
    let mut p = Vec::new();
    encode_mtdata2(&[(xdi, PacketValue::Floats(&[1.5]))], &mut p).unwrap();
    assert_eq!(p, [0x08, 0x12, 6, 0x80, 0, 0, 0, 0x00, 0x01]);
    // -1.5 = 0xFFFE_8000_0000 (48-bit two's complement).
    let mut p = Vec::new();
    encode_mtdata2(&[(xdi, PacketValue::Floats(&[-1.5]))], &mut p).unwrap();
    assert_eq!(p, [0x08, 0x12, 6, 0x80, 0, 0, 0, 0xFF, 0xFE]);
    assert_eq!(MtData2::decode(&p).unwrap().temperature, Some(-1.5));
    // Largest and smallest.
    let d = [0x08, 0x12, 6, 0xFF, 0xFF, 0xFF, 0xFF, 0x7F, 0xFF];
    assert_eq!(
        MtData2::decode(&d).unwrap().temperature,
        Some(32767.0 + 4_294_967_295.0 / 4_294_967_296.0)
    );
    let d = [0x08, 0x12, 6, 0, 0, 0, 0, 0x80, 0x00];
    assert_eq!(MtData2::decode(&d).unwrap().temperature, Some(-32768.0));
}

#[test]
fn fp1220_and_float64_vectors() {
    let xdi = Xdi::new(DataType::Acceleration, Precision::Fp1220, CoordSys::Enu);
    assert_eq!(xdi, Xdi(0x4021));
    let mut p = Vec::new();
    encode_mtdata2(&[(xdi, PacketValue::Floats(&[1.0, -0.5, 9.81]))], &mut p).unwrap();
    assert_eq!(&p[..3], &[0x40, 0x21, 12]);
    assert_eq!(&p[3..7], &0x0010_0000i32.to_be_bytes());
    assert_eq!(&p[7..11], &(-0x0008_0000i32).to_be_bytes());
    let acc = MtData2::decode(&p).unwrap().acceleration.unwrap();
    assert_eq!(acc[..2], [1.0, -0.5]);
    assert!((acc[2] - 9.81).abs() < 1.0 / 1_048_576.0);
    // Out of range for 12.20.
    let err = encode_mtdata2(&[(xdi, PacketValue::Floats(&[3000.0, 0.0, 0.0]))], &mut p);
    assert!(err.is_err());
    let xdi = Xdi::new(DataType::RateOfTurn, Precision::Float64, CoordSys::Ned);
    assert_eq!(xdi, Xdi(0x8027));
    assert_eq!(xdi.coord_sys(), CoordSys::Ned);
    let mut p = Vec::new();
    encode_mtdata2(&[(xdi, PacketValue::Floats(&[0.1, 0.2, 0.3]))], &mut p).unwrap();
    assert_eq!(p.len(), 3 + 24);
    assert_eq!(
        MtData2::decode(&p).unwrap().rate_of_turn,
        Some([0.1, 0.2, 0.3])
    );
}

#[test]
fn device_id_and_codes() {
    let id = DeviceId(0x0160_1234);
    assert!(id.is_mti10_series());
    assert_eq!(id.device_type(), mti_driver::xbus::DeviceType::Imu);
    assert_eq!(
        DeviceId(0x0360_0001).device_type(),
        mti_driver::xbus::DeviceType::Ahrs
    );
    assert!(!DeviceId(0x0370_0001).is_mti10_series());
    assert_eq!(id.to_string(), "01601234");
    assert!(
        ErrorCode::DATA_OVERFLOW
            .explanation()
            .contains("lower the output rate")
    );
    assert!(
        ErrorCode::DATA_OVERFLOW
            .explanation()
            .contains("raise the baud rate")
    );
    for c in [4u8, 32, 33, 41, 53] {
        assert_ne!(ErrorCode(c).name(), "Unknown", "{c}");
    }
    for (code, bps) in [
        (0x80, 921_600),
        (0x0A, 921_600),
        (0x00, 460_800),
        (0x01, 230_400),
        (0x02, 115_200),
        (0x04, 57_600),
        (0x05, 38_400),
        (0x07, 19_200),
        (0x09, 9_600),
        (0x0C, 2_000_000),
        (0x0D, 4_000_000),
    ] {
        assert_eq!(BaudCode(code).bps(), Some(bps));
        if code != 0x0A {
            assert_eq!(BaudCode::from_bps(bps), Some(BaudCode(code)));
        }
    }
    // Error 41 through the JSON tool.
    let f = frame_bytes(mid::ERROR, &[41]).unwrap();
    let mut out = Vec::new();
    mti_driver::xbus::decode_to_json(&f[..], &mut out).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["mid"], "Error");
    assert_eq!(v["data"]["code"], 41);
    assert_eq!(v["data"]["name"], "DataOverflow");
}

#[test]
fn malformed_frames_in_json_tool() {
    // A valid frame whose MTData2 payload is truncated, then a good GoToConfigAck.
    let mut bytes = frame_bytes(mid::MT_DATA2, &[0x40, 0x20, 12, 0, 0]).unwrap();
    bytes.extend(frame_bytes(mid::GO_TO_CONFIG_ACK, &[]).unwrap());
    bytes.extend(frame_bytes(mid::DEVICE_ID, &[1, 2]).unwrap());
    let mut out = Vec::new();
    let s = mti_driver::xbus::decode_to_json(&bytes[..], &mut out).unwrap();
    assert_eq!((s.frames, s.malformed), (3, 2));
    let lines: Vec<serde_json::Value> = std::str::from_utf8(&out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines[0]["mid"], "MTData2");
    assert!(lines[0]["error"].as_str().unwrap().contains("truncated"));
    assert_eq!(lines[0]["raw"], "40200c0000");
    assert_eq!(lines[1]["mid"], "GoToConfigAck");
    assert_eq!(lines[2]["mid"], "DeviceID");
    assert!(lines[2]["error"].is_string());
}
