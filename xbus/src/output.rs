//! Output configurations: the outputs a host can request ([`Output`], in a [`PrecisionName`]),
//! the SetOutputConfiguration built from them ([`build`]), and the wire arithmetic (bytes per
//! MTData2 frame, line rate needed) that both the driver and the emulator use.
//!
//! With the feature `serde`, [`Output`] and [`PrecisionName`] are (de)serialised by the names
//! of `driver.outputs` and `driver.precision`.

use crate::{CoordSys, DataType, OutputSetting, Precision, Xdi};

/// One output the driver can request (`driver.outputs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Output {
    /// Acceleration, m/s².
    Acc,
    /// Rate of turn, rad/s.
    Gyr,
    /// Magnetic field, a.u.
    Mag,
    /// Temperature, °C.
    Temperature,
    /// StatusWord.
    StatusWord,
    /// PacketCounter (in every packet).
    PacketCounter,
    /// SampleTimeFine (in every packet).
    SampleTimeFine,
}

impl Output {
    /// Every output, in the order they are requested.
    pub const ALL: [Output; 7] = [
        Output::PacketCounter,
        Output::SampleTimeFine,
        Output::Acc,
        Output::Gyr,
        Output::Mag,
        Output::Temperature,
        Output::StatusWord,
    ];

    /// The MTData2 type of this output.
    pub fn data_type(self) -> DataType {
        match self {
            Output::Acc => DataType::Acceleration,
            Output::Gyr => DataType::RateOfTurn,
            Output::Mag => DataType::MagneticField,
            Output::Temperature => DataType::Temperature,
            Output::StatusWord => DataType::StatusWord,
            Output::PacketCounter => DataType::PacketCounter,
            Output::SampleTimeFine => DataType::SampleTimeFine,
        }
    }

    /// Whether this output goes in every packet (rate 0xFFFF) rather than at the output rate.
    pub fn every_packet(self) -> bool {
        matches!(self, Output::PacketCounter | Output::SampleTimeFine)
    }
}

/// The float precision of the requested outputs (`driver.precision`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "lowercase")
)]
pub enum PrecisionName {
    /// IEEE-754 single, 4 bytes per value (default).
    #[default]
    Float32,
    /// Fixed point 12.20, 4 bytes per value.
    Fp1220,
    /// Fixed point 16.32, 6 bytes per value.
    Fp1632,
    /// IEEE-754 double, 8 bytes per value.
    Float64,
}

impl PrecisionName {
    /// The codec's precision.
    pub fn precision(self) -> Precision {
        match self {
            PrecisionName::Float32 => Precision::Float32,
            PrecisionName::Fp1220 => Precision::Fp1220,
            PrecisionName::Fp1632 => Precision::Fp1632,
            PrecisionName::Float64 => Precision::Float64,
        }
    }
}

/// The SetOutputConfiguration for `outputs` at `rate_hz` (Hz) in `precision` (ENU). Counter
/// and time go in every packet; duplicates are requested once.
pub fn build(rate_hz: u16, outputs: &[Output], precision: Precision) -> Vec<OutputSetting> {
    let mut settings: Vec<OutputSetting> = Vec::new();
    for o in Output::ALL.iter().filter(|o| outputs.contains(o)) {
        let xdi = Xdi::new(o.data_type(), precision, CoordSys::Enu);
        let rate = if o.every_packet() {
            OutputSetting::EVERY_PACKET
        } else {
            rate_hz
        };
        settings.push(OutputSetting { xdi, rate });
    }
    settings
}

/// The packet rate (Hz) of a configuration: the highest rate of an output that is not
/// "every packet"; `None` when there is none.
pub fn packet_rate(settings: &[OutputSetting]) -> Option<u16> {
    settings
        .iter()
        .filter(|s| s.rate != OutputSetting::EVERY_PACKET)
        .map(|s| s.rate)
        .max()
}

/// Payload bytes of an MTData2 message holding every output of `settings` once (each packet
/// is a 3-byte header plus its data; unknown XDIs count as 0 data bytes).
pub fn payload_len(settings: &[OutputSetting]) -> usize {
    settings
        .iter()
        .map(|s| 3 + s.xdi.expected_size().unwrap_or(0))
        .sum()
}

/// Bytes on the wire of one MTData2 frame holding every output of `settings` (header,
/// extended length when needed, checksum).
pub fn frame_len(settings: &[OutputSetting]) -> usize {
    crate::frame::wire_len(payload_len(settings))
}

/// Line rate (Bd, 10 bits per byte: start, 8 data, stop) that `settings` need at their packet
/// rate; 0 without a packet rate.
pub fn required_baud(settings: &[OutputSetting]) -> u64 {
    packet_rate(settings).map_or(0, |r| frame_len(settings) as u64 * u64::from(r) * 10)
}

/// A human-readable list: `Acceleration float32 @100 Hz, PacketCounter @every packet, …`.
pub fn describe(settings: &[OutputSetting]) -> String {
    settings
        .iter()
        .map(|s| {
            let name = s
                .xdi
                .data_type()
                .map_or_else(|| s.xdi.hex(), |t| t.name().to_owned());
            let prec = match s.xdi.data_type() {
                Some(t) if t.is_float() => format!(" {}", s.xdi.precision().name()),
                _ => String::new(),
            };
            if s.rate == OutputSetting::EVERY_PACKET {
                format!("{name}{prec} @every packet")
            } else {
                format!("{name}{prec} @{} Hz", s.rate)
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_outputs_match_the_doc_example_sizes() {
        let s = build(100, &Output::ALL, Precision::Float32);
        assert_eq!(s.len(), 7);
        assert_eq!(s[0].xdi, Xdi(0x1020));
        assert_eq!(s[0].rate, OutputSetting::EVERY_PACKET);
        assert_eq!(s[2].xdi, Xdi(0x4020));
        assert_eq!(s[2].rate, 100);
        // counter, time, acc, gyr, mag in float32: 62 bytes on the wire (docs/xbus.md)
        let five = build(
            100,
            &[
                Output::PacketCounter,
                Output::SampleTimeFine,
                Output::Acc,
                Output::Gyr,
                Output::Mag,
            ],
            Precision::Float32,
        );
        assert_eq!(frame_len(&five), 62);
        assert_eq!(required_baud(&five), 62_000);
        let f64s = build(100, &[Output::Acc], Precision::Float64);
        assert_eq!(f64s[0].xdi, Xdi(0x4023));
        assert_eq!(frame_len(&f64s), 5 + 3 + 24);
        assert!(describe(&s).contains("Acceleration Float32 @100 Hz"));
    }
}
