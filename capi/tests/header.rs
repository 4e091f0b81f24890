//! The checked-in C header is what cbindgen generates from this crate now, and its layout
//! constants are the Rust types' sizes and offsets.

use core::mem::{offset_of, size_of};
use mti_schemas::{FilteredImuSample, RawImuSample};
use std::collections::BTreeMap;
use std::path::Path;

fn generate() -> String {
    let dir = env!("CARGO_MANIFEST_DIR");
    let config = cbindgen::Config::from_file(Path::new(dir).join("cbindgen.toml"))
        .expect("capi/cbindgen.toml parses");
    let mut out = Vec::new();
    cbindgen::Builder::new()
        .with_crate(dir)
        .with_config(config)
        .generate()
        .expect("cbindgen generates the header")
        .write(&mut out);
    String::from_utf8(out).expect("the header is UTF-8")
}

fn header_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("include/mti.h")
}

#[test]
fn the_checked_in_header_is_what_cbindgen_generates() {
    let fresh = generate();
    let path = header_path();
    if std::env::var_os("MTI_BLESS").is_some() {
        std::fs::write(&path, &fresh).expect("writing include/mti.h");
    }
    let checked_in = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        checked_in == fresh,
        "{} differs from what cbindgen generates now; regenerate it with \
         MTI_BLESS=1 cargo test -p mti-capi --test header",
        path.display()
    );
}

/// `#define NAME VALUE` lines of the header with a numeric value.
fn defines(header: &str) -> BTreeMap<String, u64> {
    header
        .lines()
        .filter_map(|l| {
            let (name, value) = l.strip_prefix("#define ")?.split_once(' ')?;
            let value = value.trim();
            let v = if let Some(shift) = value.strip_prefix("(1 << ") {
                1u64 << shift.trim_end_matches(')').parse::<u32>().ok()?
            } else {
                value.parse().ok()?
            };
            Some((name.to_owned(), v))
        })
        .collect()
}

/// The field names of `typedef struct NAME { … } NAME;` in the header, in order.
fn struct_fields(header: &str, name: &str) -> Vec<String> {
    let start = header
        .find(&format!("typedef struct {name} {{"))
        .unwrap_or_else(|| panic!("no struct {name} in the header"));
    let body = &header[start..];
    let end = body.find(&format!("}} {name};")).expect("end of struct");
    body[..end]
        .lines()
        .skip(1)
        .map(str::trim)
        .filter(|l| l.ends_with(';') && !l.starts_with("/*") && !l.starts_with('*'))
        .filter_map(|l| {
            let decl = l.trim_end_matches(';');
            let last = decl.split_whitespace().last()?;
            Some(last.split('[').next()?.to_owned())
        })
        .collect()
}

#[test]
fn header_sizes_and_offsets_are_the_rust_types() {
    let header = std::fs::read_to_string(header_path()).expect("include/mti.h");
    let d = defines(&header);
    let get = |k: &str| -> usize {
        *d.get(k)
            .unwrap_or_else(|| panic!("{k} is not defined in include/mti.h")) as usize
    };
    assert_eq!(get("MTI_RAW_IMU_SAMPLE_SIZE"), size_of::<RawImuSample>());
    assert_eq!(
        get("MTI_FILTERED_IMU_SAMPLE_SIZE"),
        size_of::<FilteredImuSample>()
    );
    let raw = [
        ("seq", offset_of!(RawImuSample, seq)),
        ("session", offset_of!(RawImuSample, session)),
        ("packet_counter", offset_of!(RawImuSample, packet_counter)),
        (
            "sample_time_fine",
            offset_of!(RawImuSample, sample_time_fine),
        ),
        ("stamp_ns", offset_of!(RawImuSample, stamp_ns)),
        ("recv_ns", offset_of!(RawImuSample, recv_ns)),
        ("publish_ns", offset_of!(RawImuSample, publish_ns)),
        ("present", offset_of!(RawImuSample, present)),
        ("status_word", offset_of!(RawImuSample, status_word)),
        ("acc", offset_of!(RawImuSample, acc)),
        ("gyr", offset_of!(RawImuSample, gyr)),
        ("mag", offset_of!(RawImuSample, mag)),
        ("quat", offset_of!(RawImuSample, quat)),
        ("temperature", offset_of!(RawImuSample, temperature)),
    ];
    for (field, off) in raw {
        assert_eq!(
            get(&format!(
                "MTI_RAW_IMU_SAMPLE_OFFSET_{}",
                field.to_uppercase()
            )),
            off,
            "{field}"
        );
    }
    // every field of the C structs has its offset constant (a new field needs one)
    for (name, prefix, listed) in [
        (
            "MtiRawImuSample",
            "MTI_RAW_IMU_SAMPLE",
            mti::layout::RAW_FIELDS,
        ),
        (
            "MtiFilteredImuSample",
            "MTI_FILTERED_IMU_SAMPLE",
            mti::layout::FILTERED_FIELDS,
        ),
    ] {
        let fields = struct_fields(&header, name);
        let names: Vec<&str> = listed.iter().map(|(f, _)| *f).collect();
        assert_eq!(fields, names, "fields of {name} against mti::layout");
        for (field, off) in listed {
            assert_eq!(
                get(&format!("{prefix}_OFFSET_{}", field.to_uppercase())),
                *off,
                "{name}.{field}"
            );
        }
    }
    let filtered = mti::layout::FILTERED_FIELDS;
    assert_eq!(
        filtered
            .iter()
            .find(|(f, _)| *f == "r_hat")
            .map(|(_, o)| *o),
        Some(offset_of!(FilteredImuSample, r_hat))
    );
    assert_eq!(
        get("MTI_PRESENT_GYR"),
        mti_schemas::flags::present::GYR as usize
    );
    assert_eq!(
        get("MTI_FILTER_GAP"),
        mti_schemas::flags::filter::GAP as usize
    );
}
