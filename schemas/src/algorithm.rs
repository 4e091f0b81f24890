//! The filter algorithms a `FilteredImuSample` can come from.

use serde::{Deserialize, Serialize};

/// A filter algorithm of the MSHARKF family (see `docs/msharkf.md`), as a stable numeric code
/// in shared memory and a lower-case name in JSON, TOML and on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
#[repr(u32)]
pub enum Algorithm {
    /// Output equals input.
    None = 0,
    /// Fixed-gain Kalman filter.
    Kf = 1,
    /// Sage–Husa adaptive Kalman filter.
    Shakf = 2,
    /// Adaptive robust Kalman filter (three-segment factor, fixed R).
    Arkf = 3,
    /// Improved Sage–Husa adaptive robust Kalman filter (the default).
    #[default]
    Msharkf = 4,
}

impl Algorithm {
    /// Every algorithm, in code order.
    pub const ALL: [Algorithm; 5] = [
        Algorithm::None,
        Algorithm::Kf,
        Algorithm::Shakf,
        Algorithm::Arkf,
        Algorithm::Msharkf,
    ];

    /// The numeric code stored in `FilteredImuSample::algorithm`.
    pub const fn code(self) -> u32 {
        self as u32
    }

    /// The algorithm of a numeric code, if the code is known.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.code() == code)
    }

    /// The lower-case name (`"msharkf"`, …).
    pub const fn name(self) -> &'static str {
        match self {
            Algorithm::None => "none",
            Algorithm::Kf => "kf",
            Algorithm::Shakf => "shakf",
            Algorithm::Arkf => "arkf",
            Algorithm::Msharkf => "msharkf",
        }
    }
}

impl std::fmt::Display for Algorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Algorithm {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|a| a.name() == s)
            .ok_or_else(|| {
                format!("unknown algorithm `{s}`: expected one of none, kf, shakf, arkf, msharkf")
            })
    }
}

/// Serde helper: a `u32` algorithm code written and read as the algorithm's name.
pub mod as_name {
    use super::Algorithm;
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the code as its name, or as the number when the code is unknown.
    pub fn serialize<S: Serializer>(code: &u32, s: S) -> Result<S::Ok, S::Error> {
        match Algorithm::from_code(*code) {
            Some(a) => s.serialize_str(a.name()),
            None => s.serialize_u32(*code),
        }
    }

    /// Reads a name (or a bare code) back into the code.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum NameOrCode {
            Name(Algorithm),
            Code(u32),
        }
        Ok(match NameOrCode::deserialize(d)? {
            NameOrCode::Name(a) => a.code(),
            NameOrCode::Code(c) => c,
        })
    }
}
