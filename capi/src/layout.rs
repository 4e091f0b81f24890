//! The sizes and field offsets of the shared-memory sample structs, and the contract's
//! constants (flag bits, event ids, type names), as the C header states them. Each value is
//! checked against the Rust type at compile time here (a layout change stops this crate from
//! building until the numbers, and so the header, follow), and the header asserts the same
//! numbers against its own structs with `_Static_assert`.

use core::mem::{offset_of, size_of};
use mti_schemas::{FilteredImuSample, RawImuSample};

/// Size of `MtiRawImuSample`, bytes.
pub const MTI_RAW_IMU_SAMPLE_SIZE: usize = 176;
const _: () = assert!(MTI_RAW_IMU_SAMPLE_SIZE == size_of::<RawImuSample>());
/// Offset of `MtiRawImuSample::seq`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_SEQ: usize = 0;
const _: () = assert!(MTI_RAW_IMU_SAMPLE_OFFSET_SEQ == offset_of!(RawImuSample, seq));
/// Offset of `MtiRawImuSample::session`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_SESSION: usize = 8;
const _: () = assert!(MTI_RAW_IMU_SAMPLE_OFFSET_SESSION == offset_of!(RawImuSample, session));
/// Offset of `MtiRawImuSample::packet_counter`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_PACKET_COUNTER: usize = 16;
const _: () =
    assert!(MTI_RAW_IMU_SAMPLE_OFFSET_PACKET_COUNTER == offset_of!(RawImuSample, packet_counter));
/// Offset of `MtiRawImuSample::sample_time_fine`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_SAMPLE_TIME_FINE: usize = 24;
const _: () = assert!(
    MTI_RAW_IMU_SAMPLE_OFFSET_SAMPLE_TIME_FINE == offset_of!(RawImuSample, sample_time_fine)
);
/// Offset of `MtiRawImuSample::stamp_ns`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_STAMP_NS: usize = 32;
const _: () = assert!(MTI_RAW_IMU_SAMPLE_OFFSET_STAMP_NS == offset_of!(RawImuSample, stamp_ns));
/// Offset of `MtiRawImuSample::recv_ns`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_RECV_NS: usize = 40;
const _: () = assert!(MTI_RAW_IMU_SAMPLE_OFFSET_RECV_NS == offset_of!(RawImuSample, recv_ns));
/// Offset of `MtiRawImuSample::publish_ns`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_PUBLISH_NS: usize = 48;
const _: () = assert!(MTI_RAW_IMU_SAMPLE_OFFSET_PUBLISH_NS == offset_of!(RawImuSample, publish_ns));
/// Offset of `MtiRawImuSample::present`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_PRESENT: usize = 56;
const _: () = assert!(MTI_RAW_IMU_SAMPLE_OFFSET_PRESENT == offset_of!(RawImuSample, present));
/// Offset of `MtiRawImuSample::status_word`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_STATUS_WORD: usize = 60;
const _: () =
    assert!(MTI_RAW_IMU_SAMPLE_OFFSET_STATUS_WORD == offset_of!(RawImuSample, status_word));
/// Offset of `MtiRawImuSample::acc`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_ACC: usize = 64;
const _: () = assert!(MTI_RAW_IMU_SAMPLE_OFFSET_ACC == offset_of!(RawImuSample, acc));
/// Offset of `MtiRawImuSample::gyr`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_GYR: usize = 88;
const _: () = assert!(MTI_RAW_IMU_SAMPLE_OFFSET_GYR == offset_of!(RawImuSample, gyr));
/// Offset of `MtiRawImuSample::mag`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_MAG: usize = 112;
const _: () = assert!(MTI_RAW_IMU_SAMPLE_OFFSET_MAG == offset_of!(RawImuSample, mag));
/// Offset of `MtiRawImuSample::quat`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_QUAT: usize = 136;
const _: () = assert!(MTI_RAW_IMU_SAMPLE_OFFSET_QUAT == offset_of!(RawImuSample, quat));
/// Offset of `MtiRawImuSample::temperature`, bytes.
pub const MTI_RAW_IMU_SAMPLE_OFFSET_TEMPERATURE: usize = 168;
const _: () =
    assert!(MTI_RAW_IMU_SAMPLE_OFFSET_TEMPERATURE == offset_of!(RawImuSample, temperature));
/// Size of `MtiFilteredImuSample`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_SIZE: usize = 336;
const _: () = assert!(MTI_FILTERED_IMU_SAMPLE_SIZE == size_of::<FilteredImuSample>());
/// Offset of `MtiFilteredImuSample::seq`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_SEQ: usize = 0;
const _: () = assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_SEQ == offset_of!(FilteredImuSample, seq));
/// Offset of `MtiFilteredImuSample::session`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_SESSION: usize = 8;
const _: () =
    assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_SESSION == offset_of!(FilteredImuSample, session));
/// Offset of `MtiFilteredImuSample::stamp_ns`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_STAMP_NS: usize = 16;
const _: () =
    assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_STAMP_NS == offset_of!(FilteredImuSample, stamp_ns));
/// Offset of `MtiFilteredImuSample::recv_ns`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_RECV_NS: usize = 24;
const _: () =
    assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_RECV_NS == offset_of!(FilteredImuSample, recv_ns));
/// Offset of `MtiFilteredImuSample::raw_publish_ns`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_RAW_PUBLISH_NS: usize = 32;
const _: () = assert!(
    MTI_FILTERED_IMU_SAMPLE_OFFSET_RAW_PUBLISH_NS == offset_of!(FilteredImuSample, raw_publish_ns)
);
/// Offset of `MtiFilteredImuSample::publish_ns`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_PUBLISH_NS: usize = 40;
const _: () =
    assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_PUBLISH_NS == offset_of!(FilteredImuSample, publish_ns));
/// Offset of `MtiFilteredImuSample::algorithm`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_ALGORITHM: usize = 48;
const _: () =
    assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_ALGORITHM == offset_of!(FilteredImuSample, algorithm));
/// Offset of `MtiFilteredImuSample::flags`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_FLAGS: usize = 52;
const _: () = assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_FLAGS == offset_of!(FilteredImuSample, flags));
/// Offset of `MtiFilteredImuSample::present`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_PRESENT: usize = 56;
const _: () =
    assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_PRESENT == offset_of!(FilteredImuSample, present));
/// Offset of `MtiFilteredImuSample::status_word`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_STATUS_WORD: usize = 60;
const _: () = assert!(
    MTI_FILTERED_IMU_SAMPLE_OFFSET_STATUS_WORD == offset_of!(FilteredImuSample, status_word)
);
/// Offset of `MtiFilteredImuSample::acc`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_ACC: usize = 64;
const _: () = assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_ACC == offset_of!(FilteredImuSample, acc));
/// Offset of `MtiFilteredImuSample::gyr`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_GYR: usize = 88;
const _: () = assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_GYR == offset_of!(FilteredImuSample, gyr));
/// Offset of `MtiFilteredImuSample::mag`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_MAG: usize = 112;
const _: () = assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_MAG == offset_of!(FilteredImuSample, mag));
/// Offset of `MtiFilteredImuSample::temperature`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_TEMPERATURE: usize = 136;
const _: () = assert!(
    MTI_FILTERED_IMU_SAMPLE_OFFSET_TEMPERATURE == offset_of!(FilteredImuSample, temperature)
);
/// Offset of `MtiFilteredImuSample::alpha`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_ALPHA: usize = 144;
const _: () = assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_ALPHA == offset_of!(FilteredImuSample, alpha));
/// Offset of `MtiFilteredImuSample::r_hat`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_R_HAT: usize = 192;
const _: () = assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_R_HAT == offset_of!(FilteredImuSample, r_hat));
/// Offset of `MtiFilteredImuSample::noise_std`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_NOISE_STD: usize = 240;
const _: () =
    assert!(MTI_FILTERED_IMU_SAMPLE_OFFSET_NOISE_STD == offset_of!(FilteredImuSample, noise_std));
/// Offset of `MtiFilteredImuSample::smoothing_tau_s`, bytes.
pub const MTI_FILTERED_IMU_SAMPLE_OFFSET_SMOOTHING_TAU_S: usize = 288;
const _: () = assert!(
    MTI_FILTERED_IMU_SAMPLE_OFFSET_SMOOTHING_TAU_S
        == offset_of!(FilteredImuSample, smoothing_tau_s)
);

/// Alignment of both sample structs, bytes.
pub const MTI_SAMPLE_ALIGN: usize = 8;
const _: () = assert!(MTI_SAMPLE_ALIGN == core::mem::align_of::<RawImuSample>());
const _: () = assert!(MTI_SAMPLE_ALIGN == core::mem::align_of::<FilteredImuSample>());

/// The fields of each sample struct with their offsets, for tests that compare the header.
pub const RAW_FIELDS: &[(&str, usize)] = &[
    ("seq", MTI_RAW_IMU_SAMPLE_OFFSET_SEQ),
    ("session", MTI_RAW_IMU_SAMPLE_OFFSET_SESSION),
    ("packet_counter", MTI_RAW_IMU_SAMPLE_OFFSET_PACKET_COUNTER),
    (
        "sample_time_fine",
        MTI_RAW_IMU_SAMPLE_OFFSET_SAMPLE_TIME_FINE,
    ),
    ("stamp_ns", MTI_RAW_IMU_SAMPLE_OFFSET_STAMP_NS),
    ("recv_ns", MTI_RAW_IMU_SAMPLE_OFFSET_RECV_NS),
    ("publish_ns", MTI_RAW_IMU_SAMPLE_OFFSET_PUBLISH_NS),
    ("present", MTI_RAW_IMU_SAMPLE_OFFSET_PRESENT),
    ("status_word", MTI_RAW_IMU_SAMPLE_OFFSET_STATUS_WORD),
    ("acc", MTI_RAW_IMU_SAMPLE_OFFSET_ACC),
    ("gyr", MTI_RAW_IMU_SAMPLE_OFFSET_GYR),
    ("mag", MTI_RAW_IMU_SAMPLE_OFFSET_MAG),
    ("quat", MTI_RAW_IMU_SAMPLE_OFFSET_QUAT),
    ("temperature", MTI_RAW_IMU_SAMPLE_OFFSET_TEMPERATURE),
];

/// See [`RAW_FIELDS`].
pub const FILTERED_FIELDS: &[(&str, usize)] = &[
    ("seq", MTI_FILTERED_IMU_SAMPLE_OFFSET_SEQ),
    ("session", MTI_FILTERED_IMU_SAMPLE_OFFSET_SESSION),
    ("stamp_ns", MTI_FILTERED_IMU_SAMPLE_OFFSET_STAMP_NS),
    ("recv_ns", MTI_FILTERED_IMU_SAMPLE_OFFSET_RECV_NS),
    (
        "raw_publish_ns",
        MTI_FILTERED_IMU_SAMPLE_OFFSET_RAW_PUBLISH_NS,
    ),
    ("publish_ns", MTI_FILTERED_IMU_SAMPLE_OFFSET_PUBLISH_NS),
    ("algorithm", MTI_FILTERED_IMU_SAMPLE_OFFSET_ALGORITHM),
    ("flags", MTI_FILTERED_IMU_SAMPLE_OFFSET_FLAGS),
    ("present", MTI_FILTERED_IMU_SAMPLE_OFFSET_PRESENT),
    ("status_word", MTI_FILTERED_IMU_SAMPLE_OFFSET_STATUS_WORD),
    ("acc", MTI_FILTERED_IMU_SAMPLE_OFFSET_ACC),
    ("gyr", MTI_FILTERED_IMU_SAMPLE_OFFSET_GYR),
    ("mag", MTI_FILTERED_IMU_SAMPLE_OFFSET_MAG),
    ("temperature", MTI_FILTERED_IMU_SAMPLE_OFFSET_TEMPERATURE),
    ("alpha", MTI_FILTERED_IMU_SAMPLE_OFFSET_ALPHA),
    ("r_hat", MTI_FILTERED_IMU_SAMPLE_OFFSET_R_HAT),
    ("noise_std", MTI_FILTERED_IMU_SAMPLE_OFFSET_NOISE_STD),
    (
        "smoothing_tau_s",
        MTI_FILTERED_IMU_SAMPLE_OFFSET_SMOOTHING_TAU_S,
    ),
];

// ---- the contract's constants ----

use mti_schemas::flags::{filter, present};

/// `present` bit: see `mti_schemas::flags::present::ACC`.
pub const MTI_PRESENT_ACC: u32 = 1 << 0;
const _: () = assert!(MTI_PRESENT_ACC == present::ACC);
/// `present` bit: see `mti_schemas::flags::present::GYR`.
pub const MTI_PRESENT_GYR: u32 = 1 << 1;
const _: () = assert!(MTI_PRESENT_GYR == present::GYR);
/// `present` bit: see `mti_schemas::flags::present::MAG`.
pub const MTI_PRESENT_MAG: u32 = 1 << 2;
const _: () = assert!(MTI_PRESENT_MAG == present::MAG);
/// `present` bit: see `mti_schemas::flags::present::QUAT`.
pub const MTI_PRESENT_QUAT: u32 = 1 << 3;
const _: () = assert!(MTI_PRESENT_QUAT == present::QUAT);
/// `present` bit: see `mti_schemas::flags::present::TEMPERATURE`.
pub const MTI_PRESENT_TEMPERATURE: u32 = 1 << 4;
const _: () = assert!(MTI_PRESENT_TEMPERATURE == present::TEMPERATURE);
/// `present` bit: see `mti_schemas::flags::present::STATUS_WORD`.
pub const MTI_PRESENT_STATUS_WORD: u32 = 1 << 5;
const _: () = assert!(MTI_PRESENT_STATUS_WORD == present::STATUS_WORD);
/// `present` bit: see `mti_schemas::flags::present::PACKET_COUNTER`.
pub const MTI_PRESENT_PACKET_COUNTER: u32 = 1 << 6;
const _: () = assert!(MTI_PRESENT_PACKET_COUNTER == present::PACKET_COUNTER);
/// `present` bit: see `mti_schemas::flags::present::SAMPLE_TIME_FINE`.
pub const MTI_PRESENT_SAMPLE_TIME_FINE: u32 = 1 << 7;
const _: () = assert!(MTI_PRESENT_SAMPLE_TIME_FINE == present::SAMPLE_TIME_FINE);
/// `FilteredImuSample::flags` bit: see `mti_schemas::flags::filter::RESET`.
pub const MTI_FILTER_RESET: u32 = 1 << 0;
const _: () = assert!(MTI_FILTER_RESET == filter::RESET);
/// `FilteredImuSample::flags` bit: see `mti_schemas::flags::filter::GAP`.
pub const MTI_FILTER_GAP: u32 = 1 << 1;
const _: () = assert!(MTI_FILTER_GAP == filter::GAP);
/// `FilteredImuSample::flags` bit: see `mti_schemas::flags::filter::NONFINITE_INPUT`.
pub const MTI_FILTER_NONFINITE_INPUT: u32 = 1 << 2;
const _: () = assert!(MTI_FILTER_NONFINITE_INPUT == filter::NONFINITE_INPUT);
/// `FilteredImuSample::flags` bit: see `mti_schemas::flags::filter::ADAPTIVE_ACTIVE`.
pub const MTI_FILTER_ADAPTIVE_ACTIVE: u32 = 1 << 3;
const _: () = assert!(MTI_FILTER_ADAPTIVE_ACTIVE == filter::ADAPTIVE_ACTIVE);
/// `FilteredImuSample::flags` bit: see `mti_schemas::flags::filter::OUTLIER`.
pub const MTI_FILTER_OUTLIER: u32 = 1 << 4;
const _: () = assert!(MTI_FILTER_OUTLIER == filter::OUTLIER);
/// `FilteredImuSample::flags` bit: see `mti_schemas::flags::filter::DIVERGENCE_RESET`.
pub const MTI_FILTER_DIVERGENCE_RESET: u32 = 1 << 5;
const _: () = assert!(MTI_FILTER_DIVERGENCE_RESET == filter::DIVERGENCE_RESET);
/// `FilteredImuSample::flags` bit: see `mti_schemas::flags::filter::NEW_SESSION`.
pub const MTI_FILTER_NEW_SESSION: u32 = 1 << 6;
const _: () = assert!(MTI_FILTER_NEW_SESSION == filter::NEW_SESSION);
/// `FilteredImuSample::flags` bit: see `mti_schemas::flags::filter::R_CLAMPED`.
pub const MTI_FILTER_R_CLAMPED: u32 = 1 << 7;
const _: () = assert!(MTI_FILTER_R_CLAMPED == filter::R_CLAMPED);
/// `FilteredImuSample::flags` bit: see `mti_schemas::flags::filter::PASSTHROUGH`.
pub const MTI_FILTER_PASSTHROUGH: u32 = 1 << 8;
const _: () = assert!(MTI_FILTER_PASSTHROUGH == filter::PASSTHROUGH);
/// `FilteredImuSample::algorithm` code of `none`.
pub const MTI_ALGORITHM_NONE: u32 = 0;
const _: () = assert!(MTI_ALGORITHM_NONE == mti_schemas::Algorithm::None.code());
/// `FilteredImuSample::algorithm` code of `kf`.
pub const MTI_ALGORITHM_KF: u32 = 1;
const _: () = assert!(MTI_ALGORITHM_KF == mti_schemas::Algorithm::Kf.code());
/// `FilteredImuSample::algorithm` code of `shakf`.
pub const MTI_ALGORITHM_SHAKF: u32 = 2;
const _: () = assert!(MTI_ALGORITHM_SHAKF == mti_schemas::Algorithm::Shakf.code());
/// `FilteredImuSample::algorithm` code of `arkf`.
pub const MTI_ALGORITHM_ARKF: u32 = 3;
const _: () = assert!(MTI_ALGORITHM_ARKF == mti_schemas::Algorithm::Arkf.code());
/// `FilteredImuSample::algorithm` code of `msharkf`.
pub const MTI_ALGORITHM_MSHARKF: u32 = 4;
const _: () = assert!(MTI_ALGORITHM_MSHARKF == mti_schemas::Algorithm::Msharkf.code());
/// Event id the publisher notifies after each sample.
pub const MTI_EVENT_SAMPLE: usize = 0;
const _: () = assert!(MTI_EVENT_SAMPLE == mti_transport::EVENT_SAMPLE);
/// Event id iceoryx2 emits when a publisher's notifier is created.
pub const MTI_EVENT_PUBLISHER_UP: usize = 1;
const _: () = assert!(MTI_EVENT_PUBLISHER_UP == mti_transport::EVENT_PUBLISHER_UP);
/// Event id iceoryx2 emits when a publisher's notifier is dropped.
pub const MTI_EVENT_PUBLISHER_DOWN: usize = 2;
const _: () = assert!(MTI_EVENT_PUBLISHER_DOWN == mti_transport::EVENT_PUBLISHER_DOWN);
/// Event id iceoryx2 emits when a publisher's notifier is found dead.
pub const MTI_EVENT_PUBLISHER_DEAD: usize = 3;
const _: () = assert!(MTI_EVENT_PUBLISHER_DEAD == mti_transport::EVENT_PUBLISHER_DEAD);
/// Samples a subscriber may hold borrowed at once (inside the library; C copies out).
pub const MTI_MAX_BORROWED: usize = 16;
const _: () = assert!(MTI_MAX_BORROWED == mti_transport::MAX_BORROWED);
/// Largest `buffer_size` a subscription may ask for.
pub const MTI_MAX_BUFFER_SIZE: usize = 4096;
const _: () = assert!(MTI_MAX_BUFFER_SIZE == mti_transport::MAX_BUFFER_SIZE);

/// iceoryx2 type name of the raw sample.
pub const MTI_RAW_IMU_SAMPLE_TYPE_NAME: &str = "mti.RawImuSample.v1";
/// iceoryx2 type name of the filtered sample.
pub const MTI_FILTERED_IMU_SAMPLE_TYPE_NAME: &str = "mti.FilteredImuSample.v2";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_match_the_rust_types() {
        // SAFETY: type_name only returns the static string set by the derive.
        let (raw, filtered) = unsafe {
            (
                <RawImuSample as iceoryx2::prelude::ZeroCopySend>::type_name(),
                <FilteredImuSample as iceoryx2::prelude::ZeroCopySend>::type_name(),
            )
        };
        assert_eq!(raw, MTI_RAW_IMU_SAMPLE_TYPE_NAME);
        assert_eq!(filtered, MTI_FILTERED_IMU_SAMPLE_TYPE_NAME);
    }
}
