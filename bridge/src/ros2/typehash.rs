//! RIHS01 type hashes (ROS 2 REP 2011): the SHA-256 of a message type's description (its
//! fields' names and types, and those of every type it refers to) in the JSON form the ROS 2
//! type-description generator hashes, without default values. rmw_zenoh puts the hash in a
//! topic's key expression and liveliness token.

use sha2::{Digest, Sha256};

/// A field's type as `type_description_interfaces/msg/FieldType` numbers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldKind {
    /// A nested message, by name.
    Nested(&'static str),
    /// `int32`.
    Int32,
    /// `uint32`.
    Uint32,
    /// `float64`.
    Float64,
    /// An unbounded `string`.
    String,
}

impl FieldKind {
    fn type_id(self) -> u32 {
        match self {
            FieldKind::Nested(_) => 1,
            FieldKind::Int32 => 6,
            FieldKind::Uint32 => 7,
            FieldKind::Float64 => 11,
            FieldKind::String => 17,
        }
    }

    fn nested_name(self) -> &'static str {
        match self {
            FieldKind::Nested(n) => n,
            _ => "",
        }
    }
}

/// One field of a message: its name, its element type and, for a fixed-size array, the
/// number of elements.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    /// The field name.
    pub name: &'static str,
    /// The element type.
    pub kind: FieldKind,
    /// `Some(n)` for a fixed array `T[n]`.
    pub array: Option<u32>,
}

const fn field(name: &'static str, kind: FieldKind) -> Field {
    Field {
        name,
        kind,
        array: None,
    }
}

const fn array(name: &'static str, kind: FieldKind, n: u32) -> Field {
    Field {
        name,
        kind,
        array: Some(n),
    }
}

/// A message type: its full name (`pkg/msg/Name`) and fields.
#[derive(Debug, Clone, Copy)]
pub struct TypeDescription {
    /// `pkg/msg/Name`.
    pub name: &'static str,
    /// The fields in declaration order.
    pub fields: &'static [Field],
}

/// `builtin_interfaces/msg/Time`.
pub const TIME: TypeDescription = TypeDescription {
    name: "builtin_interfaces/msg/Time",
    fields: &[
        field("sec", FieldKind::Int32),
        field("nanosec", FieldKind::Uint32),
    ],
};
/// `std_msgs/msg/Header`.
pub const HEADER: TypeDescription = TypeDescription {
    name: "std_msgs/msg/Header",
    fields: &[
        field("stamp", FieldKind::Nested(TIME.name)),
        field("frame_id", FieldKind::String),
    ],
};
/// `geometry_msgs/msg/Quaternion`.
pub const QUATERNION: TypeDescription = TypeDescription {
    name: "geometry_msgs/msg/Quaternion",
    fields: &[
        field("x", FieldKind::Float64),
        field("y", FieldKind::Float64),
        field("z", FieldKind::Float64),
        field("w", FieldKind::Float64),
    ],
};
/// `geometry_msgs/msg/Vector3`.
pub const VECTOR3: TypeDescription = TypeDescription {
    name: "geometry_msgs/msg/Vector3",
    fields: &[
        field("x", FieldKind::Float64),
        field("y", FieldKind::Float64),
        field("z", FieldKind::Float64),
    ],
};
/// `sensor_msgs/msg/Imu`.
pub const IMU: TypeDescription = TypeDescription {
    name: "sensor_msgs/msg/Imu",
    fields: &[
        field("header", FieldKind::Nested(HEADER.name)),
        field("orientation", FieldKind::Nested(QUATERNION.name)),
        array("orientation_covariance", FieldKind::Float64, 9),
        field("angular_velocity", FieldKind::Nested(VECTOR3.name)),
        array("angular_velocity_covariance", FieldKind::Float64, 9),
        field("linear_acceleration", FieldKind::Nested(VECTOR3.name)),
        array("linear_acceleration_covariance", FieldKind::Float64, 9),
    ],
};
/// `sensor_msgs/msg/MagneticField`.
pub const MAGNETIC_FIELD: TypeDescription = TypeDescription {
    name: "sensor_msgs/msg/MagneticField",
    fields: &[
        field("header", FieldKind::Nested(HEADER.name)),
        field("magnetic_field", FieldKind::Nested(VECTOR3.name)),
        array("magnetic_field_covariance", FieldKind::Float64, 9),
    ],
};
/// `sensor_msgs/msg/Temperature`.
pub const TEMPERATURE: TypeDescription = TypeDescription {
    name: "sensor_msgs/msg/Temperature",
    fields: &[
        field("header", FieldKind::Nested(HEADER.name)),
        field("temperature", FieldKind::Float64),
        field("variance", FieldKind::Float64),
    ],
};

const KNOWN: [TypeDescription; 7] = [
    TIME,
    HEADER,
    QUATERNION,
    VECTOR3,
    IMU,
    MAGNETIC_FIELD,
    TEMPERATURE,
];

fn find(name: &str) -> Option<&'static TypeDescription> {
    KNOWN.iter().find(|t| t.name == name)
}

/// Every type `t` refers to, directly or not, sorted by name.
fn referenced(t: &TypeDescription) -> Vec<&'static TypeDescription> {
    let mut out: Vec<&'static TypeDescription> = Vec::new();
    let mut todo: Vec<&'static str> = t
        .fields
        .iter()
        .map(|f| f.kind.nested_name())
        .filter(|n| !n.is_empty())
        .collect();
    while let Some(name) = todo.pop() {
        if out.iter().any(|o| o.name == name) {
            continue;
        }
        if let Some(d) = find(name) {
            out.push(d);
            todo.extend(
                d.fields
                    .iter()
                    .map(|f| f.kind.nested_name())
                    .filter(|n| !n.is_empty()),
            );
        }
    }
    out.sort_by_key(|d| d.name);
    out
}

/// A type description in the hashed JSON form (Python `json.dumps` with `", "` and `": "`
/// separators, keys in the generator's order).
fn description_json(t: &TypeDescription, out: &mut String) {
    out.push_str("{\"type_name\": \"");
    out.push_str(t.name);
    out.push_str("\", \"fields\": [");
    for (i, f) in t.fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        // a fixed array's id is the element's + 48
        let (type_id, capacity) = match f.array {
            Some(n) => (f.kind.type_id() + 48, n),
            None => (f.kind.type_id(), 0),
        };
        out.push_str(&format!(
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {type_id}, \"capacity\": {capacity}, \"string_capacity\": 0, \"nested_type_name\": \"{}\"}}}}",
            f.name,
            f.kind.nested_name()
        ));
    }
    out.push_str("]}");
}

/// The JSON text whose SHA-256 is the type's RIHS01 hash.
pub fn hashed_json(t: &TypeDescription) -> String {
    let mut s = String::from("{\"type_description\": ");
    description_json(t, &mut s);
    s.push_str(", \"referenced_type_descriptions\": [");
    for (i, r) in referenced(t).iter().enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        description_json(r, &mut s);
    }
    s.push_str("]}");
    s
}

/// The type's hash as rmw_zenoh writes it: `RIHS01_` and 64 lowercase hex digits.
pub fn rihs01(t: &TypeDescription) -> String {
    let digest = Sha256::digest(hashed_json(t).as_bytes());
    let mut s = String::with_capacity(7 + 64);
    s.push_str("RIHS01_");
    for b in digest {
        s.push_str(&format!("{b:02x}"));
    }
    s
}

/// The DDS type name rmw_zenoh puts in key expressions: `pkg::msg::dds_::Name_`.
pub fn dds_type_name(t: &TypeDescription) -> String {
    let mut parts = t.name.split('/');
    let (pkg, kind, name) = (
        parts.next().unwrap_or_default(),
        parts.next().unwrap_or_default(),
        parts.next().unwrap_or_default(),
    );
    format!("{pkg}::{kind}::dds_::{name}_")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_imu_hash_is_the_one_ros2_publishes() {
        // the hash of sensor_msgs/msg/Imu in ROS 2 Jazzy and later (rmw_zenoh key expressions)
        assert_eq!(
            rihs01(&IMU),
            "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b"
        );
        assert_eq!(dds_type_name(&IMU), "sensor_msgs::msg::dds_::Imu_");
    }

    #[test]
    fn the_other_hashes_stay_put() {
        // computed by this module (which reproduces the Imu hash above); a change here
        // would make ROS 2 nodes see another type
        assert_eq!(
            rihs01(&MAGNETIC_FIELD),
            "RIHS01_e80f32f56a20486c9923008fc1a1db07bbb273cbbf6a5b3bfa00835ee00e4dff"
        );
        assert_eq!(
            rihs01(&TEMPERATURE),
            "RIHS01_72514a14126ab9f8a9abec974c78e5610a367b59db5da355ff1fb982d5bad4b8"
        );
    }

    #[test]
    fn referenced_types_are_sorted_and_complete() {
        let names: Vec<_> = referenced(&IMU).iter().map(|t| t.name).collect();
        assert_eq!(
            names,
            [
                "builtin_interfaces/msg/Time",
                "geometry_msgs/msg/Quaternion",
                "geometry_msgs/msg/Vector3",
                "std_msgs/msg/Header"
            ]
        );
        let names: Vec<_> = referenced(&TEMPERATURE).iter().map(|t| t.name).collect();
        assert_eq!(
            names,
            ["builtin_interfaces/msg/Time", "std_msgs/msg/Header"]
        );
    }
}
