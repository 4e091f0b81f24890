//! MTData2 (MID 0x36): a sequence of packets `{XDI u16}{size u8}{size bytes}`.
//!
//! The low nibble of an XDI is its format: bits 0–1 the precision of float-valued outputs,
//! bits 2–3 the coordinate system. Types match on `xdi & 0xFFF0`; unknown types are skipped
//! by their size and kept raw.
//!
//! The data types are declared once, in the `data_types!` table of this file: the
//! [`DataType`] enum, its XDI and name lookups, the [`Layout`], the fields of [`MtData2`],
//! encoding ([`MtData2::value_of`], [`MtData2::encode`]) and decoding all come from it.
//! Adding an output type is one row (and its doc line), for example AltitudeEllipsoid:
//!
//! ```text
//! /// AltitudeEllipsoid (0x5020): m above the WGS84 ellipsoid.
//! AltitudeEllipsoid = 0x5020, "AltitudeEllipsoid", altitude_ellipsoid: Float;
//! ```
//!
//! The kinds are `Float` (one value), `Floats(n)`, `U8`, `U16`, `U32` and `Utc`; a type whose
//! coordinate bits matter adds `, coord = orientation_coord` (or `velocity_coord`).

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

/// The MTData2 data types, declared once: each row is
/// `Variant = XDI, "name in docs/xbus.md", field: Kind [, coord = field]`, where `Kind` is
/// `Float` (one value), `Floats(n)`, `U8`, `U16`, `U32` or `Utc`, and `coord = …` names the
/// [`MtData2`] field that takes the XDI's coordinate bits. From this table come the
/// [`DataType`] enum, [`DataType::ALL`], the XDI and name lookups, the [`Layout`], the fields
/// of [`MtData2`], [`MtData2::value_of`] (encoding) and the decoding of each packet.
macro_rules! data_types {
    ($(
        $(#[$doc:meta])*
        $variant:ident = $xdi:literal, $name:literal, $field:ident: $kind:ident $(($n:literal))?
            $(, coord = $coord:ident)?;
    )*) => {
        /// The MTData2 output types this codec knows (`docs/xbus.md`).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum DataType {
            $( $(#[$doc])* $variant, )*
        }

        impl DataType {
            /// Every known type, in XDI order.
            pub const ALL: [DataType; [$($xdi),*].len()] = [$(DataType::$variant),*];

            /// The type identified by `xdi & 0xFFF0`, if known.
            pub fn from_xdi(xdi: u16) -> Option<Self> {
                match xdi & 0xFFF0 {
                    $( $xdi => Some(DataType::$variant), )*
                    _ => None,
                }
            }

            /// The XDI of this type with format nibble 0 (float32, ENU).
            pub fn base_xdi(self) -> u16 {
                match self {
                    $( DataType::$variant => $xdi, )*
                }
            }

            /// The name exactly as in `docs/xbus.md` (used as the JSON key of the decode tool).
            pub fn name(self) -> &'static str {
                match self {
                    $( DataType::$variant => $name, )*
                }
            }

            /// How the data is laid out.
            pub fn layout(self) -> Layout {
                match self {
                    $( DataType::$variant => layout_of!($kind $(($n))?), )*
                }
            }
        }

        /// A decoded MTData2 message. Float outputs are converted to f64 whatever their wire
        /// precision; `None` means the output was absent.
        #[derive(Debug, Clone, PartialEq, Default)]
        pub struct MtData2 {
            $( $(#[$doc])* pub $field: field_of!($kind $(($n))?), )*
            /// Coordinate system of the orientation outputs (quaternion, matrix, Euler angles).
            pub orientation_coord: Option<CoordSys>,
            /// Coordinate system of VelocityXYZ.
            pub velocity_coord: Option<CoordSys>,
            /// Packets of unknown types, in wire order.
            pub unknown: Vec<RawPacket>,
        }

        impl MtData2 {
            /// The value this struct holds for `ty`, as an encodable [`PacketValue`].
            pub fn value_of(&self, ty: DataType) -> Option<PacketValue<'_>> {
                match ty {
                    $( DataType::$variant => value_of!($kind $(($n))?, self.$field), )*
                }
            }

            /// The coordinate system this struct holds for the outputs of `ty` (orientation,
            /// velocity); `None` for a type without coordinate bits.
            pub fn coord_of(&self, ty: DataType) -> Option<CoordSys> {
                match ty {
                    $( DataType::$variant => None $( .or(self.$coord) )?, )*
                }
            }

            /// Stores the packet `p` of the known type `ty` (its data checked against the
            /// type's layout and the XDI's precision).
            fn store(&mut self, ty: DataType, p: &Packet<'_>) -> Result<(), MtData2Error> {
                let (d, prec) = (p.data, p.xdi.precision());
                let mismatch = || MtData2Error::SizeMismatch {
                    xdi: p.xdi.0,
                    name: ty.name(),
                    expected: ty.data_size(prec),
                    actual: d.len(),
                };
                match ty {
                    $( DataType::$variant => {
                        self.$field = Some(decode_of!($kind $(($n))?, d, prec, mismatch));
                        $( self.$coord = Some(p.xdi.coord_sys()); )?
                    } )*
                }
                Ok(())
            }
        }
    };
}

/// The [`Layout`] of a table kind.
macro_rules! layout_of {
    (Float) => {
        Layout::Floats(1)
    };
    (Floats($n:literal)) => {
        Layout::Floats($n)
    };
    (U8) => {
        Layout::U8
    };
    (U16) => {
        Layout::U16
    };
    (U32) => {
        Layout::U32
    };
    (Utc) => {
        Layout::Utc
    };
}

/// The [`MtData2`] field type of a table kind.
macro_rules! field_of {
    (Float) => { Option<f64> };
    (Floats($n:literal)) => { Option<[f64; $n]> };
    (U8) => { Option<u8> };
    (U16) => { Option<u16> };
    (U32) => { Option<u32> };
    (Utc) => { Option<UtcTime> };
}

/// The [`PacketValue`] of a field of a table kind.
macro_rules! value_of {
    (Float, $v:expr) => {
        $v.as_ref()
            .map(|t| PacketValue::Floats(std::slice::from_ref(t)))
    };
    (Floats($n:literal), $v:expr) => {
        $v.as_ref().map(|a| PacketValue::Floats(a))
    };
    (U8, $v:expr) => {
        $v.map(PacketValue::U8)
    };
    (U16, $v:expr) => {
        $v.map(PacketValue::U16)
    };
    (U32, $v:expr) => {
        $v.map(PacketValue::U32)
    };
    (Utc, $v:expr) => {
        $v.map(PacketValue::Utc)
    };
}

/// Decodes the data `$d` of a table kind (returns the size mismatch from the enclosing
/// function when it does not fit).
macro_rules! decode_of {
    (Float, $d:ident, $prec:ident, $mismatch:ident) => {{
        let [t] = floats::<1>($d, $prec).ok_or_else($mismatch)?;
        t
    }};
    (Floats($n:literal), $d:ident, $prec:ident, $mismatch:ident) => {
        floats::<$n>($d, $prec).ok_or_else($mismatch)?
    };
    (U8, $d:ident, $prec:ident, $mismatch:ident) => {
        match *$d {
            [b] => b,
            _ => return Err($mismatch()),
        }
    };
    (U16, $d:ident, $prec:ident, $mismatch:ident) => {
        match *$d {
            [a, b] => u16::from_be_bytes([a, b]),
            _ => return Err($mismatch()),
        }
    };
    (U32, $d:ident, $prec:ident, $mismatch:ident) => {
        match *$d {
            [a, b, c, e] => u32::from_be_bytes([a, b, c, e]),
            _ => return Err($mismatch()),
        }
    };
    (Utc, $d:ident, $prec:ident, $mismatch:ident) => {{
        let arr: &[u8; UtcTime::SIZE] = $d.try_into().map_err(|_| $mismatch())?;
        UtcTime::from_bytes(arr)
    }};
}

data_types! {
    /// Temperature (0x0810): °C.
    Temperature = 0x0810, "Temperature", temperature: Float;
    /// UtcTime (0x1010): [`UtcTime`], 12 bytes.
    UtcTime = 0x1010, "UtcTime", utc_time: Utc;
    /// PacketCounter (0x1020): u16, wraps at 65536.
    PacketCounter = 0x1020, "PacketCounter", packet_counter: U16;
    /// SampleTimeFine (0x1060): u32 ticks of 10 kHz (100 µs), wraps.
    SampleTimeFine = 0x1060, "SampleTimeFine", sample_time_fine: U32;
    /// SampleTimeCoarse (0x1070): u32 seconds.
    SampleTimeCoarse = 0x1070, "SampleTimeCoarse", sample_time_coarse: U32;
    /// Quaternion (0x2010): w, x, y, z (unitless).
    Quaternion = 0x2010, "Quaternion", quaternion: Floats(4), coord = orientation_coord;
    /// RotationMatrix (0x2020): 9 values (unitless), in wire order.
    RotationMatrix = 0x2020, "RotationMatrix", rotation_matrix: Floats(9), coord = orientation_coord;
    /// EulerAngles (0x2030): roll, pitch, yaw in degrees.
    EulerAngles = 0x2030, "EulerAngles", euler_angles: Floats(3), coord = orientation_coord;
    /// BaroPressure (0x3010): u32 Pa.
    BaroPressure = 0x3010, "BaroPressure", baro_pressure: U32;
    /// DeltaV (0x4010): x, y, z in m/s.
    DeltaV = 0x4010, "DeltaV", delta_v: Floats(3);
    /// Acceleration (0x4020): x, y, z in m/s², sensor frame, gravity included.
    Acceleration = 0x4020, "Acceleration", acceleration: Floats(3);
    /// FreeAcceleration (0x4030): x, y, z in m/s².
    FreeAcceleration = 0x4030, "FreeAcceleration", free_acceleration: Floats(3);
    /// AccelerationHR (0x4040): x, y, z in m/s².
    AccelerationHr = 0x4040, "AccelerationHR", acceleration_hr: Floats(3);
    /// RateOfTurn (0x8020): x, y, z in rad/s.
    RateOfTurn = 0x8020, "RateOfTurn", rate_of_turn: Floats(3);
    /// DeltaQ (0x8030): quaternion increment w, x, y, z (unitless).
    DeltaQ = 0x8030, "DeltaQ", delta_q: Floats(4);
    /// RateOfTurnHR (0x8040): x, y, z in rad/s.
    RateOfTurnHr = 0x8040, "RateOfTurnHR", rate_of_turn_hr: Floats(3);
    /// MagneticField (0xC020): x, y, z in arbitrary units (≈1 = earth field).
    MagneticField = 0xC020, "MagneticField", magnetic_field: Floats(3);
    /// VelocityXYZ (0xD010): x, y, z in m/s.
    VelocityXyz = 0xD010, "VelocityXYZ", velocity_xyz: Floats(3), coord = velocity_coord;
    /// StatusByte (0xE010): bits 0–7 of StatusWord.
    StatusByte = 0xE010, "StatusByte", status_byte: U8;
    /// StatusWord (0xE020): bit 0 self-test, 1 filter valid, 2 GNSS fix, 8–16 clipping.
    StatusWord = 0xE020, "StatusWord", status_word: U32;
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
    /// The type with this `docs/xbus.md` name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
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
        for p in packets(payload) {
            let p = p?;
            match p.xdi.data_type() {
                Some(ty) => self.store(ty, &p)?,
                None => self.unknown.push(RawPacket {
                    xdi: p.xdi,
                    data: p.data.to_vec(),
                }),
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every row of the table: its XDI and name find it, and a packet of its layout in each
    /// precision decodes into its field and encodes back to the same bytes.
    #[test]
    fn every_row_of_the_table_round_trips() {
        assert_eq!(DataType::ALL.len(), 20);
        for ty in DataType::ALL {
            assert_eq!(DataType::from_xdi(ty.base_xdi() | 0x000F), Some(ty));
            assert_eq!(DataType::from_name(ty.name()), Some(ty));
            let precisions: &[Precision] = if ty.is_float() {
                &[
                    Precision::Float32,
                    Precision::Fp1220,
                    Precision::Fp1632,
                    Precision::Float64,
                ]
            } else {
                &[Precision::Float32]
            };
            for &p in precisions {
                let xdi = Xdi::new(ty, p, CoordSys::Ned);
                // data of the right size: bytes 1, 2, 3, … (a valid UtcTime is not needed)
                let data: Vec<u8> = (1..=ty.data_size(p)).map(|b| b as u8).collect();
                let mut payload = Vec::new();
                encode_packet(xdi, &PacketValue::Raw(&data), &mut payload).unwrap();
                let m = MtData2::decode(&payload).unwrap();
                let v = m
                    .value_of(ty)
                    .unwrap_or_else(|| panic!("{ty:?} not stored"));
                let mut again = Vec::new();
                encode_packet(xdi, &v, &mut again).unwrap();
                // every precision's values are exact in f64, so the bytes come back
                assert_eq!(again, payload, "{ty:?} {p:?}");
                let short = &payload[..payload.len() - 1];
                let mut cut = short.to_vec();
                cut[2] -= 1; // the size byte, one less
                assert!(
                    matches!(
                        MtData2::decode(&cut),
                        Err(MtData2Error::SizeMismatch { .. })
                    ),
                    "{ty:?}"
                );
            }
        }
    }
}
