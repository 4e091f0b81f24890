//! The Xbus codec against real captures: `testdata/xsens-go-1/` (MTi-G-710, float32)
//! and the MTi-300 frame of `docs/xbus.md`.

use std::collections::BTreeMap;

use mti_driver::xbus::{
    CoordSys, DataType, Frame, FrameDecoder, Message, MtData2, OutputSetting, Xdi, decode_to_json,
    frame_bytes, mid, parse_frame,
};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../testdata/xsens-go-1");

fn read(name: &str) -> Vec<u8> {
    let path = format!("{DIR}/{name}");
    std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn unhex(s: &str) -> Vec<u8> {
    let digits: Vec<u8> = s.bytes().filter(u8::is_ascii_hexdigit).collect();
    digits
        .chunks(2)
        .map(|c| u8::from_str_radix(std::str::from_utf8(c).unwrap(), 16).unwrap())
        .collect()
}

/// One golden message: list of (header, entries); entry = (key or "", value).
type GoldenMsg = Vec<(String, Vec<(String, String)>)>;

fn parse_golden(text: &str) -> Vec<GoldenMsg> {
    let mut msgs = Vec::new();
    let mut cur: GoldenMsg = Vec::new();
    for line in text.lines() {
        if line.trim().is_empty() {
            if !cur.is_empty() {
                msgs.push(std::mem::take(&mut cur));
            }
        } else if let Some(entry) = line.strip_prefix("  ") {
            let (k, v) = match entry.split_once(':') {
                // UTC times contain ':' but start with a digit.
                Some((k, v)) if !k.starts_with(|c: char| c.is_ascii_digit()) => {
                    (k.to_owned(), v.to_owned())
                }
                _ => (String::new(), entry.to_owned()),
            };
            cur.last_mut().expect("entry before header").1.push((k, v));
        } else {
            cur.push((line.trim_end_matches(':').to_owned(), Vec::new()));
        }
    }
    if !cur.is_empty() {
        msgs.push(cur);
    }
    msgs
}

fn frames_of(bytes: &[u8]) -> (Vec<(u8, Vec<u8>)>, mti_driver::xbus::DecoderStats) {
    let mut d = FrameDecoder::new();
    d.push(bytes);
    d.finish();
    let mut out = Vec::new();
    while let Some(f) = d.next_frame() {
        out.push((f.mid, f.payload.to_vec()));
    }
    (out, d.stats())
}

fn f32_at(d: &[u8], at: usize) -> f64 {
    f64::from(f32::from_be_bytes(d[at..at + 4].try_into().unwrap()))
}

fn golden_f64(v: &str) -> f64 {
    v.parse()
        .unwrap_or_else(|e| panic!("golden value {v:?}: {e}"))
}

/// Go's RFC 3339 with trailing zeros of the fraction trimmed.
fn go_utc(t: &mti_driver::xbus::UtcTime) -> String {
    let mut frac = format!("{:09}", t.ns);
    while frac.ends_with('0') {
        frac.pop();
    }
    let frac = if frac.is_empty() {
        String::new()
    } else {
        format!(".{frac}")
    };
    format!(
        "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}{frac}Z",
        t.year, t.month, t.day, t.hour, t.minute, t.second
    )
}

fn vec_check(
    got: Option<&[f64]>,
    entries: &[(String, String)],
    keys: &[&str],
    what: &str,
) -> usize {
    let got = got.unwrap_or_else(|| panic!("{what} missing"));
    assert_eq!(entries.len(), keys.len(), "{what}");
    for ((k, v), (want_key, g)) in entries.iter().zip(keys.iter().zip(got)) {
        assert_eq!(k, want_key, "{what}");
        assert_eq!(*g, golden_f64(v), "{what}.{k}");
    }
    keys.len()
}

fn raw(m: &MtData2, xdi: u16) -> &[u8] {
    &m.unknown
        .iter()
        .find(|p| p.xdi == Xdi(xdi))
        .unwrap_or_else(|| panic!("unknown packet {xdi:#06x} missing"))
        .data
}

/// (name, offset, size, signed) of GNSSPVTData (0x7010, 94 bytes).
const PVT: &[(&str, usize, usize, bool)] = &[
    ("ITOW", 0, 4, false),
    ("Year", 4, 2, false),
    ("Month", 6, 1, false),
    ("Day", 7, 1, false),
    ("Hour", 8, 1, false),
    ("Min", 9, 1, false),
    ("Sec", 10, 1, false),
    ("Valid", 11, 1, false),
    ("TAcc", 12, 4, false),
    ("Nano", 16, 4, true),
    ("FixType", 20, 1, false),
    ("Flags", 21, 1, false),
    ("NumSV", 22, 1, false),
    ("Reserved1", 23, 1, false),
    ("Lon", 24, 4, true),
    ("Lat", 28, 4, true),
    ("Height", 32, 4, true),
    ("HMSL", 36, 4, true),
    ("HAcc", 40, 4, false),
    ("VAcc", 44, 4, false),
    ("VelN", 48, 4, true),
    ("VelE", 52, 4, true),
    ("VelD", 56, 4, true),
    ("GSpeed", 60, 4, true),
    ("HeadMot", 64, 4, true),
    ("SAcc", 68, 4, false),
    ("HeadAcc", 72, 4, false),
    ("HeadVeh", 76, 4, true),
    ("GDOP", 80, 2, false),
    ("PDOP", 82, 2, false),
    ("TDOP", 84, 2, false),
    ("VDOP", 86, 2, false),
    ("HDOP", 88, 2, false),
    ("NDOP", 90, 2, false),
    ("EDOP", 92, 2, false),
];

fn int_at(d: &[u8], at: usize, size: usize, signed: bool) -> i64 {
    let b = &d[at..at + size];
    let u = b.iter().fold(0u64, |a, &x| (a << 8) | u64::from(x));
    if signed {
        let shift = 64 - 8 * size as u32;
        ((u << shift) as i64) >> shift
    } else {
        u as i64
    }
}

/// Checks one golden message against the decoded struct; returns the number of values checked.
fn check_message(i: usize, golden: &GoldenMsg, m: &MtData2, n_packets: usize) -> usize {
    assert_eq!(golden.len(), n_packets, "message {i}: packet count");
    let mut checked = 0;
    for (header, entries) in golden {
        let (name, attrs) = match header.split_once('(') {
            Some((n, a)) => (n, a.trim_end_matches(')')),
            None => (header.as_str(), ""),
        };
        let what = format!("message {i} {header}");
        let single = || -> &str {
            assert_eq!(entries.len(), 1, "{what}");
            &entries[0].1
        };
        match name {
            "PacketCounter" => {
                assert_eq!(m.packet_counter, Some(single().parse().unwrap()), "{what}");
                checked += 1;
            }
            "SampleTimeFine" => {
                assert_eq!(
                    m.sample_time_fine,
                    Some(single().parse().unwrap()),
                    "{what}"
                );
                checked += 1;
            }
            "UTCTime" => {
                assert_eq!(go_utc(m.utc_time.as_ref().unwrap()), single(), "{what}");
                checked += 1;
            }
            "StatusWord" => {
                let want = u32::from_str_radix(single(), 2).unwrap();
                assert_eq!(m.status_word, Some(want), "{what}");
                checked += 1;
            }
            "Acceleration" => {
                checked += vec_check(
                    m.acceleration.as_ref().map(|a| &a[..]),
                    entries,
                    &["X", "Y", "Z"],
                    &what,
                )
            }
            "DeltaV" => {
                checked += vec_check(
                    m.delta_v.as_ref().map(|a| &a[..]),
                    entries,
                    &["X", "Y", "Z"],
                    &what,
                )
            }
            "RateOfTurn" => {
                checked += vec_check(
                    m.rate_of_turn.as_ref().map(|a| &a[..]),
                    entries,
                    &["X", "Y", "Z"],
                    &what,
                )
            }
            "DeltaQ" => {
                checked += vec_check(
                    m.delta_q.as_ref().map(|a| &a[..]),
                    entries,
                    &["Q0", "Q1", "Q2", "Q3"],
                    &what,
                )
            }
            "EulerAngles" => {
                assert_eq!(attrs, "EastNorthUp,Float32");
                assert_eq!(m.orientation_coord, Some(CoordSys::Enu));
                checked += vec_check(
                    m.euler_angles.as_ref().map(|a| &a[..]),
                    entries,
                    &["X", "Y", "Z"],
                    &what,
                )
            }
            "VelocityXYZ" => {
                assert_eq!(attrs, "EastNorthUp,Float32");
                assert_eq!(m.velocity_coord, Some(CoordSys::Enu));
                checked += vec_check(
                    m.velocity_xyz.as_ref().map(|a| &a[..]),
                    entries,
                    &["X", "Y", "Z"],
                    &what,
                )
            }
            // Outputs outside docs/xbus.md: kept raw by the codec, checked from the raw bytes.
            "LatLon" => {
                let d = raw(m, 0x5040);
                assert_eq!(d.len(), 8);
                checked += vec_check(
                    Some(&[f32_at(d, 0), f32_at(d, 4)]),
                    entries,
                    &["Lat", "Lon"],
                    &what,
                );
            }
            "AltitudeEllipsoid" => {
                let d = raw(m, 0x5020);
                assert_eq!(d.len(), 4);
                assert_eq!(f32_at(d, 0), golden_f64(single()), "{what}");
                checked += 1;
            }
            "GNSSPVTData" => {
                let d = raw(m, 0x7010);
                assert_eq!(d.len(), 94);
                assert_eq!(entries.len(), PVT.len(), "{what}");
                for ((k, v), (name, at, size, signed)) in entries.iter().zip(PVT) {
                    assert_eq!(k, name, "{what}");
                    assert_eq!(
                        int_at(d, *at, *size, *signed),
                        v.parse::<i64>().unwrap(),
                        "{what}.{k}"
                    );
                    checked += 1;
                }
            }
            other => panic!("{what}: golden field {other} not handled"),
        }
    }
    checked
}

#[test]
fn output_bin_matches_output_golden() {
    let bin = read("output.bin");
    let golden = parse_golden(&String::from_utf8(read("output.golden")).unwrap());
    assert_eq!(golden.len(), 100);
    let (frames, stats) = frames_of(&bin);
    assert_eq!(frames.len(), 100);
    assert_eq!(stats.frames, 100);
    assert_eq!(stats.bad_checksums, 0);
    assert_eq!(stats.bytes_skipped, 0);
    assert_eq!(stats.bytes_consumed, bin.len() as u64);
    let mut checked = 0;
    for (i, ((mid_, payload), g)) in frames.iter().zip(&golden).enumerate() {
        assert_eq!(*mid_, mid::MT_DATA2);
        let m = MtData2::decode(payload).unwrap();
        let n_packets = mti_driver::xbus::packets(payload).count();
        checked += check_message(i, g, &m, n_packets);
        // The typed message is the same.
        assert_eq!(
            Message::decode(*mid_, payload).unwrap(),
            Message::MtData2(m.clone())
        );
        // Re-encoding the outputs in wire order and precision reproduces the payload.
        let xdis: Vec<Xdi> = mti_driver::xbus::packets(payload)
            .map(|p| p.unwrap().xdi)
            .collect();
        let mut again = Vec::new();
        m.encode(&xdis, &mut again).unwrap();
        assert_eq!(&again, payload, "message {i} re-encoded");
    }
    // 100 messages of 14–16 packets, 2–35 values each.
    assert!(checked > 2000, "only {checked} values checked");
}

#[test]
fn output_bin_frames_match_messages_golden() {
    let bin = read("output.bin");
    let text = String::from_utf8(read("messages.golden")).unwrap();
    let want: Vec<Vec<u8>> = text.lines().filter(|l| !l.is_empty()).map(unhex).collect();
    assert_eq!(want.len(), 100);
    let (frames, _) = frames_of(&bin);
    for (i, ((m, p), w)) in frames.iter().zip(&want).enumerate() {
        assert_eq!(&frame_bytes(*m, p).unwrap(), w, "frame {i}");
        let (f, n) = parse_frame(w).unwrap();
        assert_eq!((f.mid, f.payload, n), (*m, &p[..], w.len()));
    }
}

#[test]
fn outputconfig_bin_matches_golden() {
    let bin = read("outputconfig.bin");
    let golden = parse_golden(&String::from_utf8(read("outputconfig.golden")).unwrap());
    let golden = &golden[0];
    // outputconfig.bin is a bare payload: {XDI u16, rate u16} × 13.
    let Message::OutputConfiguration(list) =
        Message::decode(mid::SET_OUTPUT_CONFIGURATION_ACK, &bin).unwrap()
    else {
        panic!("not an OutputConfiguration");
    };
    assert_eq!(list.len(), golden.len());
    let others: BTreeMap<&str, u16> = [
        ("UTCTime", 0x1010),
        ("LatLon", 0x5040),
        ("AltitudeEllipsoid", 0x5020),
        ("GNSSPVTData", 0x7010),
    ]
    .into_iter()
    .collect();
    for (o, (header, entries)) in list.iter().zip(golden) {
        let name = header.split('(').next().unwrap();
        let xdi = DataType::from_name(name)
            .map(|t| t.base_xdi())
            .or_else(|| others.get(name).copied())
            .unwrap_or_else(|| panic!("unknown golden output {name}"));
        assert_eq!(o.xdi, Xdi(xdi), "{header}");
        if header.contains("EastNorthUp") {
            assert_eq!(o.xdi.coord_sys(), CoordSys::Enu);
        }
        let rate = match entries[0].1.as_str() {
            "Max" => OutputSetting::EVERY_PACKET,
            r => r.trim_end_matches(" Hz").parse().unwrap(),
        };
        assert_eq!(o.rate, rate, "{header}");
    }
    // Round trip, as the device's ack and as the host's set request.
    let ack = Message::OutputConfiguration(list.clone())
        .to_frame()
        .unwrap();
    assert_eq!(&ack[4..ack.len() - 1], &bin[..]);
    let set = Message::SetOutputConfiguration(list.clone())
        .to_frame()
        .unwrap();
    let (f, _) = parse_frame(&set).unwrap();
    assert_eq!(
        Message::from_frame(&f).unwrap(),
        Message::SetOutputConfiguration(list)
    );
}

const MTI300_FRAME: &str = "
FA FF 36 8B 10 20 02 A6 55 10 60 04 00 57 47 2E 20 10 10 3F 7F 7D C4 BC 10 10 7D 3B A1 57 70
BD 7E C6 56 40 20 0C BD A2 1A F8 BE 2A 8E 96 41 1D 27 A2 40 10 0C B9 4F C8 00 B9 DA 24 00 3C C9
28 80 40 30 0C 3C 02 C8 9C 3C 35 F6 C8 3C DB 0C 00 80 20 0C BB B1 7D 81 BB 96 32 00 3C 01 E8 41
80 30 10 3F 80 00 00 B6 E3 30 01 B6 C0 40 00 37 26 48 00 C0 20 0C BE 99 9C 24 3F B6 1B 56 3F 16
6A EB 30 10 04 00 01 86 DE E0 20 04 00 40 00 03 8B";

fn close(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}");
    for (g, w) in got.iter().zip(want) {
        // docs/xbus.md lists 8 decimals.
        assert!((g - w).abs() < 5e-9, "{what}: {g} vs {w}");
    }
}

#[test]
fn mti300_frame_from_docs() {
    let bytes = unhex(MTI300_FRAME);
    assert_eq!(bytes.len(), 144);
    let (f, n) = parse_frame(&bytes).unwrap();
    assert_eq!(n, 144);
    assert_eq!(f.mid, 0x36);
    assert_eq!(f.payload.len(), 139);
    assert_eq!(*bytes.last().unwrap(), 0x8B);
    let m = MtData2::decode(f.payload).unwrap();
    assert_eq!(m.packet_counter, Some(42581));
    assert_eq!(m.sample_time_fine, Some(5719854));
    close(
        &m.quaternion.unwrap(),
        &[0.99801278, -0.00879299, 0.00492375, -0.06220087],
        "quat",
    );
    close(
        &m.acceleration.unwrap(),
        &[-0.07915300, -0.16655955, 9.82217598],
        "acc",
    );
    close(
        &m.rate_of_turn.unwrap(),
        &[-0.00541657, -0.00458360, 0.00792891],
        "gyr",
    );
    close(
        &m.magnetic_field.unwrap(),
        &[-0.30001938, 1.42270923, 0.58756894],
        "mag",
    );
    assert!(m.delta_v.is_some() && m.free_acceleration.is_some() && m.delta_q.is_some());
    assert_eq!(m.delta_q.unwrap()[0], 1.0);
    assert_eq!(m.baro_pressure, Some(100062));
    assert_eq!(m.status_word, Some(0x0040_0003));
    assert_eq!(m.orientation_coord, Some(CoordSys::Enu));
    assert!(m.unknown.is_empty());

    // And through the decode tool.
    let mut out = Vec::new();
    let summary = decode_to_json(&bytes[..], &mut out).unwrap();
    assert_eq!(
        (summary.frames, summary.bad_checksums, summary.bytes_skipped),
        (1, 0, 0)
    );
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["mid"], "MTData2");
    assert_eq!(v["data"]["PacketCounter"], 42581);
    assert_eq!(v["data"]["StatusWord"], 0x0040_0003);
    assert_eq!(v["data"]["BaroPressure"], 100062);
    assert_eq!(v["data"]["Acceleration"][2], m.acceleration.unwrap()[2]);
    assert_eq!(v["data"]["MagneticField"][1], m.magnetic_field.unwrap()[1]);
}

#[test]
fn doc_example_frames() {
    let cases: &[(&str, Message)] = &[
        ("FA FF 30 00 D1", Message::GoToConfig),
        ("FA FF 10 00 F1", Message::GoToMeasurement),
        ("FA FF 00 00 01", Message::ReqDid),
        ("FA FF 40 00 C1", Message::Reset),
        ("FA FF 3F 00 C2", Message::WakeUpAck),
        (
            "FA FF 18 01 80 68",
            Message::SetBaudrate(mti_driver::xbus::BaudCode::B921600),
        ),
        (
            "FA FF 42 01 04 BA",
            Message::Error {
                code: mti_driver::xbus::ErrorCode::INVALID_MESSAGE,
                detail: vec![],
            },
        ),
        (
            "FA FF C0 10 10 20 FF FF 10 60 FF FF 40 20 00 64 80 20 00 64 CD",
            Message::SetOutputConfiguration(vec![
                OutputSetting {
                    xdi: Xdi(0x1020),
                    rate: 0xFFFF,
                },
                OutputSetting {
                    xdi: Xdi(0x1060),
                    rate: 0xFFFF,
                },
                OutputSetting {
                    xdi: Xdi(0x4020),
                    rate: 100,
                },
                OutputSetting {
                    xdi: Xdi(0x8020),
                    rate: 100,
                },
            ]),
        ),
    ];
    for (hex, msg) in cases {
        let bytes = unhex(hex);
        let (f, n): (Frame<'_>, usize) = parse_frame(&bytes).unwrap();
        assert_eq!(n, bytes.len());
        assert_eq!(&Message::from_frame(&f).unwrap(), msg, "{hex}");
        assert_eq!(msg.to_frame().unwrap(), bytes, "{hex}");
    }
    assert_eq!(mti_driver::xbus::BaudCode::B921600.bps(), Some(921_600));
}

#[test]
fn decode_to_json_on_output_bin() {
    let bin = read("output.bin");
    let mut out = Vec::new();
    let s = decode_to_json(&bin[..], &mut out).unwrap();
    assert_eq!(
        (s.frames, s.bad_checksums, s.bytes_skipped, s.malformed),
        (100, 0, 0, 0)
    );
    assert_eq!(
        s.to_string(),
        "100 frames (0 malformed), 0 bad checksums, 0 bad headers, 0 bytes skipped"
    );
    let text = std::str::from_utf8(&out).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 100);
    let (frames, _) = frames_of(&bin);
    // serde_json's default parser may be 1 ulp off; compare float arrays as printed text.
    let printed = |line: &str, key: &str, vals: &[f64]| {
        let want = format!("\"{key}\":{}", serde_json::to_string(vals).unwrap());
        assert!(line.contains(&want), "{want} not in {line}");
    };
    for ((v, (_, payload)), line) in lines.iter().zip(&frames).zip(text.lines()) {
        let m = MtData2::decode(payload).unwrap();
        assert_eq!(v["mid"], "MTData2");
        let d = &v["data"];
        assert_eq!(d["PacketCounter"], m.packet_counter.unwrap());
        assert_eq!(d["SampleTimeFine"], m.sample_time_fine.unwrap());
        let utc = m.utc_time.unwrap();
        assert_eq!(d["UtcTime"]["year"], utc.year);
        assert_eq!(d["UtcTime"]["ns"], utc.ns);
        if let Some(sw) = m.status_word {
            assert_eq!(d["StatusWord"], sw);
        }
        if let Some(acc) = m.acceleration {
            printed(line, "Acceleration", &acc);
        }
        if let Some(e) = m.euler_angles {
            printed(line, "EulerAngles", &e);
        }
        if let Some(q) = m.delta_q {
            printed(line, "DeltaQ", &q);
        }
        if let Some(g) = m.rate_of_turn {
            printed(line, "RateOfTurn", &g);
        }
        for p in &m.unknown {
            assert_eq!(d[p.xdi.hex()], mti_driver::xbus::json::hex(&p.data));
        }
        // Exactly one key per packet.
        assert_eq!(
            d.as_object().unwrap().len(),
            mti_driver::xbus::packets(payload).count()
        );
    }
    // First message, first acceleration value, exactly as in output.golden.
    assert!(text.lines().next().unwrap().contains(
        r#""Acceleration":[-0.017374228686094284,-7.255744934082031,-1.209552526473999]"#
    ));
    assert_eq!(lines[0]["data"]["0x5040"], serde_json::Value::Null);
}
