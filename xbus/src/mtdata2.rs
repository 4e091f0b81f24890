//! MTData2 (MID 0x36): a sequence of packets `{XDI u16}{size u8}{size bytes}`.
//!
//! The low nibble of an XDI is its format: bits 0–1 the precision of float-valued outputs,
//! bits 2–3 the coordinate system. Types match on `xdi & 0xFFF0`; unknown types are skipped
//! by their size and kept raw.

use thiserror::Error;

/// Scale of the fixed 12.20 format: 2²⁰.
const FP1220_SCALE: f64 = 1_048_576.0;
/// Scale of the fixed 16.32 format: 2³².
const FP1632_SCALE: f64 = 4_294_967_296.0;
/// Bytes of a packet header: XDI u16 + size u8.
pub const PACKET_HEADER: usize = 3;
/// Largest packet data size (bytes) the u8 size field allows.
pub const MAX_PACKET_DATA: usize = u8::MAX as usize;

/// Precision of float-valued outputs (XDI bits 0–1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Precision {
    /// IEEE-754 single, big-endian, 4 bytes per value.
    Float32,
    /// Fixed point 12.20: i32 BE / 2²⁰, 4 bytes per value.
    Fp1220,
    /// Fixed point 16.32: 48-bit two's complement / 2³², 6 bytes per value; on the wire the
    /// 32-bit fraction (BE) comes first, then the 16-bit integer part (BE).
    Fp1632,
    /// IEEE-754 double, big-endian, 8 bytes per value.
    Float64,
}

impl Precision {
    /// All four precisions, in code order.
    pub const ALL: [Precision; 4] = [
        Precision::Float32,
        Precision::Fp1220,
        Precision::Fp1632,
        Precision::Float64,
    ];

    /// The precision encoded in bits 0–1 of an XDI.
    pub fn from_xdi(xdi: u16) -> Self {
        match xdi & 0x3 {
            0 => Precision::Float32,
            1 => Precision::Fp1220,
            2 => Precision::Fp1632,
            _ => Precision::Float64,
        }
    }

    /// The 2-bit code of this precision.
    pub fn bits(self) -> u16 {
        match self {
            Precision::Float32 => 0,
            Precision::Fp1220 => 1,
            Precision::Fp1632 => 2,
            Precision::Float64 => 3,
        }
    }

    /// Bytes per value on the wire.
    pub fn value_size(self) -> usize {
        match self {
            Precision::Float32 | Precision::Fp1220 => 4,
            Precision::Fp1632 => 6,
            Precision::Float64 => 8,
        }
    }

    /// Name as used by the decode tool (`Float32`, `Fp1220`, `Fp1632`, `Float64`).
    pub fn name(self) -> &'static str {
        match self {
            Precision::Float32 => "Float32",
            Precision::Fp1220 => "Fp1220",
            Precision::Fp1632 => "Fp1632",
            Precision::Float64 => "Float64",
        }
    }
}

/// Coordinate system of orientation/velocity outputs (XDI bits 2–3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CoordSys {
    /// East-North-Up (bits 0b00), the default.
    Enu,
    /// North-East-Down (bits 0b01, value 0x4).
    Ned,
    /// North-West-Up (bits 0b10, value 0x8).
    Nwu,
    /// The reserved code 0xC.
    Reserved,
}

impl CoordSys {
    /// The coordinate system encoded in bits 2–3 of an XDI.
    pub fn from_xdi(xdi: u16) -> Self {
        match xdi & 0xC {
            0x0 => CoordSys::Enu,
            0x4 => CoordSys::Ned,
            0x8 => CoordSys::Nwu,
            _ => CoordSys::Reserved,
        }
    }

    /// The XDI bits (0x0, 0x4, 0x8 or 0xC) of this coordinate system.
    pub fn bits(self) -> u16 {
        match self {
            CoordSys::Enu => 0x0,
            CoordSys::Ned => 0x4,
            CoordSys::Nwu => 0x8,
            CoordSys::Reserved => 0xC,
        }
    }

    /// Short name (`ENU`, `NED`, `NWU`, `Reserved`).
    pub fn name(self) -> &'static str {
        match self {
            CoordSys::Enu => "ENU",
            CoordSys::Ned => "NED",
            CoordSys::Nwu => "NWU",
            CoordSys::Reserved => "Reserved",
        }
    }
}

/// The MTData2 output types this codec knows (`docs/xbus.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DataType {
    /// 0x0810, °C, 1 value.
    Temperature,
    /// 0x1010, [`UtcTime`], 12 bytes.
    UtcTime,
    /// 0x1020, u16, wraps at 65536.
    PacketCounter,
    /// 0x1060, u32 10 kHz ticks, wraps.
    SampleTimeFine,
    /// 0x1070, u32 seconds.
    SampleTimeCoarse,
    /// 0x2010, w, x, y, z.
    Quaternion,
    /// 0x2020, 9 values.
    RotationMatrix,
    /// 0x2030, roll, pitch, yaw, degrees.
    EulerAngles,
    /// 0x3010, u32 Pa.
    BaroPressure,
    /// 0x4010, m/s.
    DeltaV,
    /// 0x4020, m/s², sensor frame, gravity included.
    Acceleration,
    /// 0x4030, m/s².
    FreeAcceleration,
    /// 0x4040, m/s².
    AccelerationHr,
    /// 0x8020, rad/s.
    RateOfTurn,
    /// 0x8030, quaternion increment (w, x, y, z).
    DeltaQ,
    /// 0x8040, rad/s.
    RateOfTurnHr,
    /// 0xC020, a.u. (≈1 = earth field).
    MagneticField,
    /// 0xD010, m/s.
    VelocityXyz,
    /// 0xE010, u8: bits 0–7 of StatusWord.
    StatusByte,
    /// 0xE020, u32 status bits.
    StatusWord,
}

/// How the data of a [`DataType`] is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// `n` float values in the XDI's precision.
    Floats(usize),
    /// One u8.
    U8,
    /// One u16 BE.
    U16,
    /// One u32 BE.
    U32,
    /// [`UtcTime`], 12 bytes.
    Utc,
}

impl DataType {
    /// Every known type, in XDI order.
    pub const ALL: [DataType; 20] = [
        DataType::Temperature,
        DataType::UtcTime,
        DataType::PacketCounter,
        DataType::SampleTimeFine,
        DataType::SampleTimeCoarse,
        DataType::Quaternion,
        DataType::RotationMatrix,
        DataType::EulerAngles,
        DataType::BaroPressure,
        DataType::DeltaV,
        DataType::Acceleration,
        DataType::FreeAcceleration,
        DataType::AccelerationHr,
        DataType::RateOfTurn,
        DataType::DeltaQ,
        DataType::RateOfTurnHr,
        DataType::MagneticField,
        DataType::VelocityXyz,
        DataType::StatusByte,
        DataType::StatusWord,
    ];

    /// The type identified by `xdi & 0xFFF0`, if known.
    pub fn from_xdi(xdi: u16) -> Option<Self> {
        Some(match xdi & 0xFFF0 {
            0x0810 => DataType::Temperature,
            0x1010 => DataType::UtcTime,
            0x1020 => DataType::PacketCounter,
            0x1060 => DataType::SampleTimeFine,
            0x1070 => DataType::SampleTimeCoarse,
            0x2010 => DataType::Quaternion,
            0x2020 => DataType::RotationMatrix,
            0x2030 => DataType::EulerAngles,
            0x3010 => DataType::BaroPressure,
            0x4010 => DataType::DeltaV,
            0x4020 => DataType::Acceleration,
            0x4030 => DataType::FreeAcceleration,
            0x4040 => DataType::AccelerationHr,
            0x8020 => DataType::RateOfTurn,
            0x8030 => DataType::DeltaQ,
            0x8040 => DataType::RateOfTurnHr,
            0xC020 => DataType::MagneticField,
            0xD010 => DataType::VelocityXyz,
            0xE010 => DataType::StatusByte,
            0xE020 => DataType::StatusWord,
            _ => return None,
        })
    }

    /// The XDI of this type with format nibble 0 (float32, ENU).
    pub fn base_xdi(self) -> u16 {
        match self {
            DataType::Temperature => 0x0810,
            DataType::UtcTime => 0x1010,
            DataType::PacketCounter => 0x1020,
            DataType::SampleTimeFine => 0x1060,
            DataType::SampleTimeCoarse => 0x1070,
            DataType::Quaternion => 0x2010,
            DataType::RotationMatrix => 0x2020,
            DataType::EulerAngles => 0x2030,
            DataType::BaroPressure => 0x3010,
            DataType::DeltaV => 0x4010,
            DataType::Acceleration => 0x4020,
            DataType::FreeAcceleration => 0x4030,
            DataType::AccelerationHr => 0x4040,
            DataType::RateOfTurn => 0x8020,
            DataType::DeltaQ => 0x8030,
            DataType::RateOfTurnHr => 0x8040,
            DataType::MagneticField => 0xC020,
            DataType::VelocityXyz => 0xD010,
            DataType::StatusByte => 0xE010,
            DataType::StatusWord => 0xE020,
        }
    }

    /// The name exactly as in `docs/xbus.md` (used as the JSON key of the decode tool).
    pub fn name(self) -> &'static str {
        match self {
            DataType::Temperature => "Temperature",
            DataType::UtcTime => "UtcTime",
            DataType::PacketCounter => "PacketCounter",
            DataType::SampleTimeFine => "SampleTimeFine",
            DataType::SampleTimeCoarse => "SampleTimeCoarse",
            DataType::Quaternion => "Quaternion",
            DataType::RotationMatrix => "RotationMatrix",
            DataType::EulerAngles => "EulerAngles",
            DataType::BaroPressure => "BaroPressure",
            DataType::DeltaV => "DeltaV",
            DataType::Acceleration => "Acceleration",
            DataType::FreeAcceleration => "FreeAcceleration",
            DataType::AccelerationHr => "AccelerationHR",
            DataType::RateOfTurn => "RateOfTurn",
            DataType::DeltaQ => "DeltaQ",
            DataType::RateOfTurnHr => "RateOfTurnHR",
            DataType::MagneticField => "MagneticField",
            DataType::VelocityXyz => "VelocityXYZ",
            DataType::StatusByte => "StatusByte",
            DataType::StatusWord => "StatusWord",
        }
    }

    /// The type with this `docs/xbus.md` name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// How the data is laid out.
    pub fn layout(self) -> Layout {
        match self {
            DataType::Temperature => Layout::Floats(1),
            DataType::UtcTime => Layout::Utc,
            DataType::PacketCounter => Layout::U16,
            DataType::SampleTimeFine | DataType::SampleTimeCoarse => Layout::U32,
            DataType::BaroPressure | DataType::StatusWord => Layout::U32,
            DataType::StatusByte => Layout::U8,
            DataType::Quaternion | DataType::DeltaQ => Layout::Floats(4),
            DataType::RotationMatrix => Layout::Floats(9),
            DataType::EulerAngles
            | DataType::DeltaV
            | DataType::Acceleration
            | DataType::FreeAcceleration
            | DataType::AccelerationHr
            | DataType::RateOfTurn
            | DataType::RateOfTurnHr
            | DataType::MagneticField
            | DataType::VelocityXyz => Layout::Floats(3),
        }
    }

    /// Whether the XDI's precision bits apply (float-valued types).
    pub fn is_float(self) -> bool {
        matches!(self.layout(), Layout::Floats(_))
    }

    /// Data size (bytes) of one packet of this type in `precision` (ignored for integer types).
    pub fn data_size(self, precision: Precision) -> usize {
        match self.layout() {
            Layout::Floats(n) => n * precision.value_size(),
            Layout::U8 => 1,
            Layout::U16 => 2,
            Layout::U32 => 4,
            Layout::Utc => UtcTime::SIZE,
        }
    }
}

/// An XDI (data identifier): type in bits 4–15, coordinate system in bits 2–3, precision in
/// bits 0–1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Xdi(pub u16);

impl Xdi {
    /// The XDI of `ty` in `precision` and `coord` (both ignored for integer types, whose low
    /// nibble stays 0).
    pub fn new(ty: DataType, precision: Precision, coord: CoordSys) -> Self {
        if ty.is_float() {
            Xdi(ty.base_xdi() | coord.bits() | precision.bits())
        } else {
            Xdi(ty.base_xdi())
        }
    }

    /// The XDI of `ty` in float32, ENU.
    pub fn of(ty: DataType) -> Self {
        Xdi(ty.base_xdi())
    }

    /// The known type (`xdi & 0xFFF0`), if any.
    pub fn data_type(self) -> Option<DataType> {
        DataType::from_xdi(self.0)
    }

    /// The precision bits.
    pub fn precision(self) -> Precision {
        Precision::from_xdi(self.0)
    }

    /// The coordinate-system bits.
    pub fn coord_sys(self) -> CoordSys {
        CoordSys::from_xdi(self.0)
    }

    /// The expected data size (bytes) for a known type.
    pub fn expected_size(self) -> Option<usize> {
        self.data_type().map(|t| t.data_size(self.precision()))
    }

    /// `"0x1234"`: the key the decode tool uses for unknown types.
    pub fn hex(self) -> String {
        format!("{:#06x}", self.0)
    }
}

impl std::fmt::Display for Xdi {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.data_type() {
            Some(t) if t.is_float() => write!(
                f,
                "{}({},{})",
                t.name(),
                self.coord_sys().name(),
                self.precision().name()
            ),
            Some(t) => f.write_str(t.name()),
            None => write!(f, "{:#06x}", self.0),
        }
    }
}

/// UTC time of a sample (XDI 0x1010).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct UtcTime {
    /// Nanoseconds within the second.
    pub ns: u32,
    /// Year.
    pub year: u16,
    /// Month, 1–12.
    pub month: u8,
    /// Day of the month, 1–31.
    pub day: u8,
    /// Hour, 0–23.
    pub hour: u8,
    /// Minute, 0–59.
    pub minute: u8,
    /// Second, 0–60.
    pub second: u8,
    /// Validity flags (bit 0 valid date, 1 valid time of day, 2 fully resolved, per the SDK).
    pub flags: u8,
}

impl UtcTime {
    /// Wire size (bytes).
    pub const SIZE: usize = 12;

    fn from_bytes(d: &[u8; 12]) -> Self {
        let [
            n0,
            n1,
            n2,
            n3,
            y0,
            y1,
            month,
            day,
            hour,
            minute,
            second,
            flags,
        ] = *d;
        UtcTime {
            ns: u32::from_be_bytes([n0, n1, n2, n3]),
            year: u16::from_be_bytes([y0, y1]),
            month,
            day,
            hour,
            minute,
            second,
            flags,
        }
    }

    fn write(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.ns.to_be_bytes());
        out.extend_from_slice(&self.year.to_be_bytes());
        out.extend_from_slice(&[
            self.month,
            self.day,
            self.hour,
            self.minute,
            self.second,
            self.flags,
        ]);
    }
}

/// Errors decoding an MTData2 payload.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum MtData2Error {
    /// Fewer than 3 bytes remain for a packet header.
    #[error("truncated packet header at offset {offset}: {available} bytes left")]
    TruncatedHeader {
        /// Offset (bytes) of the header in the payload.
        offset: usize,
        /// Bytes left.
        available: usize,
    },
    /// A packet claims more data than the payload holds.
    #[error("truncated packet {xdi:#06x} at offset {offset}: size {size}, {available} bytes left")]
    TruncatedData {
        /// The packet's XDI.
        xdi: u16,
        /// Offset (bytes) of the packet header in the payload.
        offset: usize,
        /// Claimed data size (bytes).
        size: usize,
        /// Bytes left after the header.
        available: usize,
    },
    /// A known type whose size does not match its type and precision.
    #[error("packet {xdi:#06x} ({name}): size {actual}, expected {expected} bytes")]
    SizeMismatch {
        /// The packet's XDI.
        xdi: u16,
        /// The type's name.
        name: &'static str,
        /// Size (bytes) the type and precision call for.
        expected: usize,
        /// Size (bytes) on the wire.
        actual: usize,
    },
}

/// Errors encoding an MTData2 payload.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MtData2EncodeError {
    /// The value kind does not fit the XDI's type.
    #[error("value does not fit packet {xdi:#06x}")]
    WrongKind {
        /// The XDI.
        xdi: u16,
    },
    /// Wrong number of float values for the type.
    #[error("packet {xdi:#06x} takes {expected} values, got {actual}")]
    ValueCount {
        /// The XDI.
        xdi: u16,
        /// Values the type takes.
        expected: usize,
        /// Values supplied.
        actual: usize,
    },
    /// A value out of range (or not finite) for a fixed-point precision.
    #[error("value {value} out of range for packet {xdi:#06x} ({precision:?})")]
    OutOfRange {
        /// The XDI.
        xdi: u16,
        /// The value.
        value: f64,
        /// The precision.
        precision: Precision,
    },
    /// Packet data longer than the 255 bytes its size byte allows.
    #[error("packet {xdi:#06x}: {size} bytes exceed the 255-byte packet limit")]
    TooLarge {
        /// The XDI.
        xdi: u16,
        /// Size (bytes).
        size: usize,
    },
    /// [`MtData2::encode`] was asked for an output the struct does not hold.
    #[error("no value for packet {xdi:#06x}")]
    Missing {
        /// The XDI.
        xdi: u16,
    },
}

/// One raw packet, borrowed from the payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Packet<'a> {
    /// Data identifier.
    pub xdi: Xdi,
    /// Data bytes (`size` of them).
    pub data: &'a [u8],
}

/// Up to nine decoded float values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floats {
    vals: [f64; 9],
    len: usize,
}

impl Floats {
    /// The values.
    pub fn as_slice(&self) -> &[f64] {
        self.vals.get(..self.len).unwrap_or_default()
    }
}

/// The decoded value of a known packet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// One u8 (StatusByte).
    U8(u8),
    /// One u16 (PacketCounter).
    U16(u16),
    /// One u32 (SampleTimeFine, SampleTimeCoarse, BaroPressure, StatusWord).
    U32(u32),
    /// UtcTime.
    Utc(UtcTime),
    /// Float values, converted to f64 (units of the type).
    Floats(Floats),
}

/// Decodes `data` as `n` values of `precision`; `data.len()` must be exactly `n` values.
fn read_floats(data: &[u8], precision: Precision, n: usize) -> Option<Floats> {
    if n > 9 || data.len() != n * precision.value_size() {
        return None;
    }
    let mut vals = [0.0f64; 9];
    match precision {
        Precision::Float32 => {
            let (chunks, _) = data.as_chunks::<4>();
            for (v, c) in vals.iter_mut().zip(chunks) {
                *v = f64::from(f32::from_be_bytes(*c));
            }
        }
        Precision::Fp1220 => {
            let (chunks, _) = data.as_chunks::<4>();
            for (v, c) in vals.iter_mut().zip(chunks) {
                *v = f64::from(i32::from_be_bytes(*c)) / FP1220_SCALE;
            }
        }
        Precision::Fp1632 => {
            let (chunks, _) = data.as_chunks::<6>();
            for (v, c) in vals.iter_mut().zip(chunks) {
                *v = fp1632(c);
            }
        }
        Precision::Float64 => {
            let (chunks, _) = data.as_chunks::<8>();
            for (v, c) in vals.iter_mut().zip(chunks) {
                *v = f64::from_be_bytes(*c);
            }
        }
    }
    Some(Floats { vals, len: n })
}

/// Decodes `data` as exactly `N` values of `precision`.
#[inline]
fn floats<const N: usize>(data: &[u8], precision: Precision) -> Option<[f64; N]> {
    if data.len() != N * precision.value_size() {
        return None;
    }
    let mut vals = [0.0f64; N];
    match precision {
        Precision::Float32 => {
            for (v, c) in vals.iter_mut().zip(data.as_chunks::<4>().0) {
                *v = f64::from(f32::from_be_bytes(*c));
            }
        }
        Precision::Fp1220 => {
            for (v, c) in vals.iter_mut().zip(data.as_chunks::<4>().0) {
                *v = f64::from(i32::from_be_bytes(*c)) / FP1220_SCALE;
            }
        }
        Precision::Fp1632 => {
            for (v, c) in vals.iter_mut().zip(data.as_chunks::<6>().0) {
                *v = fp1632(c);
            }
        }
        Precision::Float64 => {
            for (v, c) in vals.iter_mut().zip(data.as_chunks::<8>().0) {
                *v = f64::from_be_bytes(*c);
            }
        }
    }
    Some(vals)
}

/// One fixed 16.32 value: 32-bit fraction (BE), then 16-bit signed integer part (BE).
#[inline]
fn fp1632(c: &[u8; 6]) -> f64 {
    let [f0, f1, f2, f3, i0, i1] = *c;
    let frac = u32::from_be_bytes([f0, f1, f2, f3]);
    let int = i16::from_be_bytes([i0, i1]);
    let fixed = (i64::from(int) << 32) | i64::from(frac);
    fixed as f64 / FP1632_SCALE
}

impl<'a> Packet<'a> {
    /// The decoded value, or `Ok(None)` for an unknown type.
    ///
    /// # Errors
    /// [`MtData2Error::SizeMismatch`] when the size does not fit the type and precision.
    pub fn value(&self) -> Result<Option<Value>, MtData2Error> {
        let Some(ty) = self.xdi.data_type() else {
            return Ok(None);
        };
        let mismatch = || MtData2Error::SizeMismatch {
            xdi: self.xdi.0,
            name: ty.name(),
            expected: ty.data_size(self.xdi.precision()),
            actual: self.data.len(),
        };
        let v = match ty.layout() {
            Layout::Floats(n) => {
                Value::Floats(read_floats(self.data, self.xdi.precision(), n).ok_or_else(mismatch)?)
            }
            Layout::U8 => match *self.data {
                [b] => Value::U8(b),
                _ => return Err(mismatch()),
            },
            Layout::U16 => match *self.data {
                [a, b] => Value::U16(u16::from_be_bytes([a, b])),
                _ => return Err(mismatch()),
            },
            Layout::U32 => match *self.data {
                [a, b, c, d] => Value::U32(u32::from_be_bytes([a, b, c, d])),
                _ => return Err(mismatch()),
            },
            Layout::Utc => {
                let arr: &[u8; 12] = self.data.try_into().map_err(|_| mismatch())?;
                Value::Utc(UtcTime::from_bytes(arr))
            }
        };
        Ok(Some(v))
    }
}

/// Iterator over the packets of an MTData2 payload; stops after the first error.
#[derive(Debug, Clone)]
pub struct Packets<'a> {
    rest: &'a [u8],
    offset: usize,
    failed: bool,
}

/// Iterates the packets of an MTData2 payload without copying.
pub fn packets(payload: &[u8]) -> Packets<'_> {
    Packets {
        rest: payload,
        offset: 0,
        failed: false,
    }
}

impl<'a> Iterator for Packets<'a> {
    type Item = Result<Packet<'a>, MtData2Error>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.rest.is_empty() {
            return None;
        }
        let offset = self.offset;
        let Some((&[x0, x1, size], rest)) = self.rest.split_first_chunk::<3>() else {
            self.failed = true;
            return Some(Err(MtData2Error::TruncatedHeader {
                offset,
                available: self.rest.len(),
            }));
        };
        let xdi = u16::from_be_bytes([x0, x1]);
        let size = usize::from(size);
        let Some((data, rest)) = rest.split_at_checked(size) else {
            self.failed = true;
            return Some(Err(MtData2Error::TruncatedData {
                xdi,
                offset,
                size,
                available: rest.len(),
            }));
        };
        self.rest = rest;
        self.offset += PACKET_HEADER + size;
        Some(Ok(Packet {
            xdi: Xdi(xdi),
            data,
        }))
    }
}

impl std::iter::FusedIterator for Packets<'_> {}

/// A packet of a type this codec does not know, kept as it was on the wire.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawPacket {
    /// Data identifier.
    pub xdi: Xdi,
    /// Data bytes.
    pub data: Vec<u8>,
}

/// A decoded MTData2 message. Float outputs are converted to f64 whatever their wire
/// precision; `None` means the output was absent.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MtData2 {
    /// PacketCounter (0x1020): u16, wraps at 65536.
    pub packet_counter: Option<u16>,
    /// SampleTimeFine (0x1060): u32 ticks of 10 kHz (100 µs), wraps.
    pub sample_time_fine: Option<u32>,
    /// SampleTimeCoarse (0x1070): u32 seconds.
    pub sample_time_coarse: Option<u32>,
    /// UtcTime (0x1010).
    pub utc_time: Option<UtcTime>,
    /// Quaternion (0x2010): w, x, y, z (unitless).
    pub quaternion: Option<[f64; 4]>,
    /// RotationMatrix (0x2020): 9 values (unitless), in wire order.
    pub rotation_matrix: Option<[f64; 9]>,
    /// EulerAngles (0x2030): roll, pitch, yaw in degrees.
    pub euler_angles: Option<[f64; 3]>,
    /// Coordinate system of the orientation outputs (quaternion, matrix, Euler angles).
    pub orientation_coord: Option<CoordSys>,
    /// Acceleration (0x4020): x, y, z in m/s², sensor frame, gravity included.
    pub acceleration: Option<[f64; 3]>,
    /// FreeAcceleration (0x4030): x, y, z in m/s².
    pub free_acceleration: Option<[f64; 3]>,
    /// AccelerationHR (0x4040): x, y, z in m/s².
    pub acceleration_hr: Option<[f64; 3]>,
    /// DeltaV (0x4010): x, y, z in m/s.
    pub delta_v: Option<[f64; 3]>,
    /// RateOfTurn (0x8020): x, y, z in rad/s.
    pub rate_of_turn: Option<[f64; 3]>,
    /// RateOfTurnHR (0x8040): x, y, z in rad/s.
    pub rate_of_turn_hr: Option<[f64; 3]>,
    /// DeltaQ (0x8030): quaternion increment w, x, y, z (unitless).
    pub delta_q: Option<[f64; 4]>,
    /// MagneticField (0xC020): x, y, z in arbitrary units (≈1 = earth field).
    pub magnetic_field: Option<[f64; 3]>,
    /// Temperature (0x0810): °C.
    pub temperature: Option<f64>,
    /// BaroPressure (0x3010): Pa.
    pub baro_pressure: Option<u32>,
    /// VelocityXYZ (0xD010): x, y, z in m/s.
    pub velocity_xyz: Option<[f64; 3]>,
    /// Coordinate system of VelocityXYZ.
    pub velocity_coord: Option<CoordSys>,
    /// StatusByte (0xE010): bits 0–7 of StatusWord.
    pub status_byte: Option<u8>,
    /// StatusWord (0xE020): bit 0 self-test, 1 filter valid, 2 GNSS fix, 8–16 clipping.
    pub status_word: Option<u32>,
    /// Packets of unknown types, in wire order.
    pub unknown: Vec<RawPacket>,
}

/// A value to encode into one MTData2 packet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PacketValue<'a> {
    /// One u8 (StatusByte).
    U8(u8),
    /// One u16 (PacketCounter).
    U16(u16),
    /// One u32 (SampleTimeFine, SampleTimeCoarse, BaroPressure, StatusWord).
    U32(u32),
    /// UtcTime.
    Utc(UtcTime),
    /// Float values (units of the type), written in the XDI's precision.
    Floats(&'a [f64]),
    /// Raw data bytes written as they are, for any XDI (unknown types, tests).
    Raw(&'a [u8]),
}

fn write_float(
    xdi: Xdi,
    precision: Precision,
    v: f64,
    out: &mut Vec<u8>,
) -> Result<(), MtData2EncodeError> {
    let range = || MtData2EncodeError::OutOfRange {
        xdi: xdi.0,
        value: v,
        precision,
    };
    match precision {
        Precision::Float32 => out.extend_from_slice(&(v as f32).to_be_bytes()),
        Precision::Float64 => out.extend_from_slice(&v.to_be_bytes()),
        Precision::Fp1220 => {
            let r = (v * FP1220_SCALE).round();
            if !(f64::from(i32::MIN)..=f64::from(i32::MAX)).contains(&r) {
                return Err(range());
            }
            out.extend_from_slice(&(r as i32).to_be_bytes());
        }
        Precision::Fp1632 => {
            const LIMIT: f64 = 140_737_488_355_328.0; // 2^47
            let r = (v * FP1632_SCALE).round();
            if !(-LIMIT..LIMIT).contains(&r) {
                return Err(range());
            }
            let fixed = r as i64;
            out.extend_from_slice(&((fixed & 0xFFFF_FFFF) as u32).to_be_bytes());
            out.extend_from_slice(&((fixed >> 32) as i16).to_be_bytes());
        }
    }
    Ok(())
}

/// Appends one packet `{xdi}{size}{data}` to `out`. Float values are rounded to the XDI's
/// precision (nearest); on error `out` is left as it was.
///
/// # Errors
/// [`MtData2EncodeError`] when the value does not fit the XDI's type or precision.
pub fn encode_packet(
    xdi: Xdi,
    value: &PacketValue<'_>,
    out: &mut Vec<u8>,
) -> Result<(), MtData2EncodeError> {
    let start = out.len();
    let r = encode_packet_inner(xdi, value, out);
    if r.is_err() {
        out.truncate(start);
    }
    r
}

fn encode_packet_inner(
    xdi: Xdi,
    value: &PacketValue<'_>,
    out: &mut Vec<u8>,
) -> Result<(), MtData2EncodeError> {
    let wrong = || MtData2EncodeError::WrongKind { xdi: xdi.0 };
    let layout = xdi.data_type().map(DataType::layout);
    out.extend_from_slice(&xdi.0.to_be_bytes());
    let size_at = out.len();
    out.push(0);
    match (*value, layout) {
        (PacketValue::Raw(bytes), _) => out.extend_from_slice(bytes),
        (PacketValue::U8(x), Some(Layout::U8)) => out.push(x),
        (PacketValue::U16(x), Some(Layout::U16)) => out.extend_from_slice(&x.to_be_bytes()),
        (PacketValue::U32(x), Some(Layout::U32)) => out.extend_from_slice(&x.to_be_bytes()),
        (PacketValue::Utc(t), Some(Layout::Utc)) => t.write(out),
        (PacketValue::Floats(vals), Some(Layout::Floats(n))) => {
            if vals.len() != n {
                return Err(MtData2EncodeError::ValueCount {
                    xdi: xdi.0,
                    expected: n,
                    actual: vals.len(),
                });
            }
            let precision = xdi.precision();
            for &v in vals {
                write_float(xdi, precision, v, out)?;
            }
        }
        _ => return Err(wrong()),
    }
    let size = out.len() - size_at - 1;
    let Ok(size_byte) = u8::try_from(size) else {
        return Err(MtData2EncodeError::TooLarge { xdi: xdi.0, size });
    };
    if let Some(b) = out.get_mut(size_at) {
        *b = size_byte;
    }
    Ok(())
}

/// Appends the MTData2 payload made of `packets`, in order, to `out` (the frame is built
/// separately, e.g. with [`Message::MtData2`](super::Message::MtData2) or
/// [`encode_frame`](super::encode_frame)). On error `out` is left as it was.
///
/// # Errors
/// [`MtData2EncodeError`] from the first packet that does not encode.
pub fn encode_mtdata2(
    packets: &[(Xdi, PacketValue<'_>)],
    out: &mut Vec<u8>,
) -> Result<(), MtData2EncodeError> {
    let start = out.len();
    for (xdi, v) in packets {
        if let Err(e) = encode_packet(*xdi, v, out) {
            out.truncate(start);
            return Err(e);
        }
    }
    Ok(())
}

impl MtData2 {
    /// The value this struct holds for `ty`, as an encodable [`PacketValue`].
    pub fn value_of(&self, ty: DataType) -> Option<PacketValue<'_>> {
        use std::slice::from_ref;
        fn f(a: &[f64]) -> PacketValue<'_> {
            PacketValue::Floats(a)
        }
        match ty {
            DataType::PacketCounter => self.packet_counter.map(PacketValue::U16),
            DataType::SampleTimeFine => self.sample_time_fine.map(PacketValue::U32),
            DataType::SampleTimeCoarse => self.sample_time_coarse.map(PacketValue::U32),
            DataType::BaroPressure => self.baro_pressure.map(PacketValue::U32),
            DataType::StatusWord => self.status_word.map(PacketValue::U32),
            DataType::StatusByte => self.status_byte.map(PacketValue::U8),
            DataType::UtcTime => self.utc_time.map(PacketValue::Utc),
            DataType::Temperature => self.temperature.as_ref().map(|t| f(from_ref(t))),
            DataType::Quaternion => self.quaternion.as_ref().map(|a| f(a)),
            DataType::RotationMatrix => self.rotation_matrix.as_ref().map(|a| f(a)),
            DataType::EulerAngles => self.euler_angles.as_ref().map(|a| f(a)),
            DataType::DeltaV => self.delta_v.as_ref().map(|a| f(a)),
            DataType::Acceleration => self.acceleration.as_ref().map(|a| f(a)),
            DataType::FreeAcceleration => self.free_acceleration.as_ref().map(|a| f(a)),
            DataType::AccelerationHr => self.acceleration_hr.as_ref().map(|a| f(a)),
            DataType::RateOfTurn => self.rate_of_turn.as_ref().map(|a| f(a)),
            DataType::DeltaQ => self.delta_q.as_ref().map(|a| f(a)),
            DataType::RateOfTurnHr => self.rate_of_turn_hr.as_ref().map(|a| f(a)),
            DataType::MagneticField => self.magnetic_field.as_ref().map(|a| f(a)),
            DataType::VelocityXyz => self.velocity_xyz.as_ref().map(|a| f(a)),
        }
    }

    /// Appends the MTData2 payload holding the outputs `xdis`, in that order and in each XDI's
    /// precision, taking the values from this struct (unknown XDIs from
    /// [`unknown`](Self::unknown)). This is how an emulator produces exactly the configured
    /// outputs. On error `out` is left as it was.
    ///
    /// # Errors
    /// [`MtData2EncodeError::Missing`] when a requested output is `None`, or any encoding error.
    pub fn encode(&self, xdis: &[Xdi], out: &mut Vec<u8>) -> Result<(), MtData2EncodeError> {
        let start = out.len();
        for &xdi in xdis {
            let missing = MtData2EncodeError::Missing { xdi: xdi.0 };
            let r = match xdi.data_type() {
                Some(ty) => match self.value_of(ty) {
                    Some(v) => encode_packet(xdi, &v, out),
                    None => Err(missing),
                },
                None => match self.unknown.iter().find(|p| p.xdi == xdi) {
                    Some(p) => encode_packet(xdi, &PacketValue::Raw(&p.data), out),
                    None => Err(missing),
                },
            };
            if let Err(e) = r {
                out.truncate(start);
                return Err(e);
            }
        }
        Ok(())
    }

    /// Decodes an MTData2 payload. Unknown types are kept raw in
    /// [`unknown`](Self::unknown); a later packet of the same type overwrites an earlier one.
    ///
    /// # Errors
    /// [`MtData2Error`] on a truncated packet or a size that does not fit the type.
    pub fn decode(payload: &[u8]) -> Result<Self, MtData2Error> {
        let mut m = MtData2::default();
        m.decode_packets(payload)?;
        Ok(m)
    }

    /// Like [`decode`](Self::decode), but into `self` (cleared first), reusing the
    /// allocation of [`unknown`](Self::unknown).
    ///
    /// # Errors
    /// As [`decode`](Self::decode); `self` then holds the packets before the bad one.
    pub fn decode_into(&mut self, payload: &[u8]) -> Result<(), MtData2Error> {
        let mut unknown = std::mem::take(&mut self.unknown);
        unknown.clear();
        *self = MtData2 {
            unknown,
            ..MtData2::default()
        };
        self.decode_packets(payload)
    }

    fn decode_packets(&mut self, payload: &[u8]) -> Result<(), MtData2Error> {
        let m = self;
        for p in packets(payload) {
            let p = p?;
            let Some(ty) = p.xdi.data_type() else {
                m.unknown.push(RawPacket {
                    xdi: p.xdi,
                    data: p.data.to_vec(),
                });
                continue;
            };
            let d = p.data;
            let prec = p.xdi.precision();
            let mismatch = || MtData2Error::SizeMismatch {
                xdi: p.xdi.0,
                name: ty.name(),
                expected: ty.data_size(prec),
                actual: d.len(),
            };
            let u32_of = || match *d {
                [a, b, c, e] => Ok(u32::from_be_bytes([a, b, c, e])),
                _ => Err(mismatch()),
            };
            match ty {
                DataType::PacketCounter => match *d {
                    [a, b] => m.packet_counter = Some(u16::from_be_bytes([a, b])),
                    _ => return Err(mismatch()),
                },
                DataType::StatusByte => match *d {
                    [b] => m.status_byte = Some(b),
                    _ => return Err(mismatch()),
                },
                DataType::SampleTimeFine => m.sample_time_fine = Some(u32_of()?),
                DataType::SampleTimeCoarse => m.sample_time_coarse = Some(u32_of()?),
                DataType::BaroPressure => m.baro_pressure = Some(u32_of()?),
                DataType::StatusWord => m.status_word = Some(u32_of()?),
                DataType::UtcTime => {
                    let arr: &[u8; 12] = d.try_into().map_err(|_| mismatch())?;
                    m.utc_time = Some(UtcTime::from_bytes(arr));
                }
                DataType::Temperature => {
                    let [t] = floats::<1>(d, prec).ok_or_else(mismatch)?;
                    m.temperature = Some(t);
                }
                DataType::Quaternion => {
                    m.quaternion = Some(floats(d, prec).ok_or_else(mismatch)?);
                    m.orientation_coord = Some(p.xdi.coord_sys());
                }
                DataType::RotationMatrix => {
                    m.rotation_matrix = Some(floats(d, prec).ok_or_else(mismatch)?);
                    m.orientation_coord = Some(p.xdi.coord_sys());
                }
                DataType::EulerAngles => {
                    m.euler_angles = Some(floats(d, prec).ok_or_else(mismatch)?);
                    m.orientation_coord = Some(p.xdi.coord_sys());
                }
                DataType::VelocityXyz => {
                    m.velocity_xyz = Some(floats(d, prec).ok_or_else(mismatch)?);
                    m.velocity_coord = Some(p.xdi.coord_sys());
                }
                DataType::DeltaV => m.delta_v = Some(floats(d, prec).ok_or_else(mismatch)?),
                DataType::Acceleration => {
                    m.acceleration = Some(floats(d, prec).ok_or_else(mismatch)?);
                }
                DataType::FreeAcceleration => {
                    m.free_acceleration = Some(floats(d, prec).ok_or_else(mismatch)?);
                }
                DataType::AccelerationHr => {
                    m.acceleration_hr = Some(floats(d, prec).ok_or_else(mismatch)?);
                }
                DataType::RateOfTurn => {
                    m.rate_of_turn = Some(floats(d, prec).ok_or_else(mismatch)?);
                }
                DataType::DeltaQ => m.delta_q = Some(floats(d, prec).ok_or_else(mismatch)?),
                DataType::RateOfTurnHr => {
                    m.rate_of_turn_hr = Some(floats(d, prec).ok_or_else(mismatch)?);
                }
                DataType::MagneticField => {
                    m.magnetic_field = Some(floats(d, prec).ok_or_else(mismatch)?);
                }
            }
        }
        Ok(())
    }
}
