//! The ROS 2 message types dmpc speaks, their DDS names and their type hashes.
//!
//! A type hash (REP 2016, "RIHS01") is `RIHS01_` and the hex SHA-256 of the JSON of the
//! type's description: the type and every type it refers to (sorted by name), each a
//! list of fields `{name, type: {type_id, capacity, string_capacity, nested_type_name}}`,
//! default values left out, written by Python's `json.dumps` with the separators
//! `", "` and `": "`. rmw_zenoh puts the hash in every key expression, so a subscriber of
//! another definition of `geometry_msgs/msg/Twist` never matches.
//!
//! The hashes are computed here from the definitions below, not copied; the tests check
//! them against the ones an independent implementation gives (rosbags' `hash_rihs01`,
//! `fixtures/make_ros2_types.py`) and against the published hashes of ROS 2 Jazzy.

use sha2::{Digest, Sha256};

/// A field's type in a type description (`type_description_interfaces/msg/FieldType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldType {
    /// `int32` (type id 6).
    Int32,
    /// `uint32` (7).
    Uint32,
    /// `float64` (11).
    Float64,
    /// `string` (17).
    String,
    /// `float64[N]`, a fixed array (11 + 48).
    Float64Array(u64),
    /// Another message (1), by its name.
    Nested(&'static str),
}

impl FieldType {
    fn type_id(self) -> u32 {
        match self {
            FieldType::Nested(_) => 1,
            FieldType::Int32 => 6,
            FieldType::Uint32 => 7,
            FieldType::Float64 => 11,
            FieldType::String => 17,
            FieldType::Float64Array(_) => 11 + 48,
        }
    }
}

/// A message definition: its name (`pkg/msg/Name`) and its fields in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageDef {
    /// `pkg/msg/Name`.
    pub name: &'static str,
    /// `(field name, type)` in declaration order.
    pub fields: &'static [(&'static str, FieldType)],
}

use FieldType::{Float64, Float64Array, Int32, Nested, Uint32};

const TIME: MessageDef = MessageDef {
    name: "builtin_interfaces/msg/Time",
    fields: &[("sec", Int32), ("nanosec", Uint32)],
};
const HEADER: MessageDef = MessageDef {
    name: "std_msgs/msg/Header",
    fields: &[
        ("stamp", Nested("builtin_interfaces/msg/Time")),
        ("frame_id", FieldType::String),
    ],
};
const POINT: MessageDef = MessageDef {
    name: "geometry_msgs/msg/Point",
    fields: &[("x", Float64), ("y", Float64), ("z", Float64)],
};
const QUATERNION: MessageDef = MessageDef {
    name: "geometry_msgs/msg/Quaternion",
    fields: &[
        ("x", Float64),
        ("y", Float64),
        ("z", Float64),
        ("w", Float64),
    ],
};
const VECTOR3: MessageDef = MessageDef {
    name: "geometry_msgs/msg/Vector3",
    fields: &[("x", Float64), ("y", Float64), ("z", Float64)],
};
const POSE: MessageDef = MessageDef {
    name: "geometry_msgs/msg/Pose",
    fields: &[
        ("position", Nested("geometry_msgs/msg/Point")),
        ("orientation", Nested("geometry_msgs/msg/Quaternion")),
    ],
};
const TWIST: MessageDef = MessageDef {
    name: "geometry_msgs/msg/Twist",
    fields: &[
        ("linear", Nested("geometry_msgs/msg/Vector3")),
        ("angular", Nested("geometry_msgs/msg/Vector3")),
    ],
};
const POSE_WITH_COVARIANCE: MessageDef = MessageDef {
    name: "geometry_msgs/msg/PoseWithCovariance",
    fields: &[
        ("pose", Nested("geometry_msgs/msg/Pose")),
        ("covariance", Float64Array(36)),
    ],
};
const TWIST_WITH_COVARIANCE: MessageDef = MessageDef {
    name: "geometry_msgs/msg/TwistWithCovariance",
    fields: &[
        ("twist", Nested("geometry_msgs/msg/Twist")),
        ("covariance", Float64Array(36)),
    ],
};

/// `geometry_msgs/msg/PoseStamped`.
pub const POSE_STAMPED: MessageDef = MessageDef {
    name: "geometry_msgs/msg/PoseStamped",
    fields: &[
        ("header", Nested("std_msgs/msg/Header")),
        ("pose", Nested("geometry_msgs/msg/Pose")),
    ],
};
/// `geometry_msgs/msg/Twist`.
pub const TWIST_MSG: MessageDef = TWIST;
/// `geometry_msgs/msg/TwistStamped`.
pub const TWIST_STAMPED: MessageDef = MessageDef {
    name: "geometry_msgs/msg/TwistStamped",
    fields: &[
        ("header", Nested("std_msgs/msg/Header")),
        ("twist", Nested("geometry_msgs/msg/Twist")),
    ],
};
/// `rosgraph_msgs/msg/Clock`.
pub const CLOCK: MessageDef = MessageDef {
    name: "rosgraph_msgs/msg/Clock",
    fields: &[("clock", Nested("builtin_interfaces/msg/Time"))],
};
/// `nav_msgs/msg/Odometry`.
pub const ODOMETRY: MessageDef = MessageDef {
    name: "nav_msgs/msg/Odometry",
    fields: &[
        ("header", Nested("std_msgs/msg/Header")),
        ("child_frame_id", FieldType::String),
        ("pose", Nested("geometry_msgs/msg/PoseWithCovariance")),
        ("twist", Nested("geometry_msgs/msg/TwistWithCovariance")),
    ],
};

/// Every definition known here (the nested ones too).
const ALL: [MessageDef; 13] = [
    TIME,
    HEADER,
    POINT,
    QUATERNION,
    VECTOR3,
    POSE,
    TWIST,
    POSE_WITH_COVARIANCE,
    TWIST_WITH_COVARIANCE,
    POSE_STAMPED,
    TWIST_STAMPED,
    CLOCK,
    ODOMETRY,
];

fn lookup(name: &str) -> Option<&'static MessageDef> {
    ALL.iter().find(|d| d.name == name)
}

impl MessageDef {
    /// The DDS type name ROS 2 maps this message to (`pkg::msg::dds_::Name_`), which
    /// rmw_zenoh also puts in its key expressions.
    ///
    /// ```
    /// assert_eq!(dmpc::ros2::types::TWIST_MSG.dds_name(), "geometry_msgs::msg::dds_::Twist_");
    /// ```
    #[must_use]
    pub fn dds_name(&self) -> String {
        let mut parts: Vec<&str> = self.name.split('/').collect();
        let last = parts.pop().unwrap_or_default();
        format!("{}::dds_::{last}_", parts.join("::"))
    }

    /// This type's hash, `RIHS01_<64 hex digits>` (REP 2016).
    ///
    /// ```
    /// assert_eq!(
    ///     dmpc::ros2::types::TWIST_MSG.type_hash(),
    ///     "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
    /// );
    /// ```
    #[must_use]
    pub fn type_hash(&self) -> String {
        let digest = Sha256::digest(self.hashable_json().as_bytes());
        let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        format!("RIHS01_{hex}")
    }

    /// The JSON that is hashed: `{"type_description": …, "referenced_type_descriptions":
    /// [… sorted by type name]}`, as `json.dumps(…, separators=(", ", ": "))` writes it.
    #[must_use]
    pub fn hashable_json(&self) -> String {
        let mut referenced: Vec<&'static MessageDef> = Vec::new();
        self.collect_referenced(&mut referenced);
        referenced.sort_by_key(|d| d.name);
        let list: Vec<String> = referenced.iter().map(|d| d.description_json()).collect();
        format!(
            "{{\"type_description\": {}, \"referenced_type_descriptions\": [{}]}}",
            self.description_json(),
            list.join(", ")
        )
    }

    fn collect_referenced(&self, out: &mut Vec<&'static MessageDef>) {
        for (_, ty) in self.fields {
            if let FieldType::Nested(name) = ty
                && let Some(def) = lookup(name)
                && !out.iter().any(|d| d.name == def.name)
            {
                out.push(def);
                def.collect_referenced(out);
            }
        }
    }

    fn description_json(&self) -> String {
        let fields: Vec<String> = self
            .fields
            .iter()
            .map(|(name, ty)| {
                let (capacity, nested) = match ty {
                    FieldType::Float64Array(n) => (*n, ""),
                    FieldType::Nested(n) => (0, *n),
                    _ => (0, ""),
                };
                format!(
                    "{{\"name\": \"{name}\", \"type\": {{\"type_id\": {}, \"capacity\": \
                     {capacity}, \"string_capacity\": 0, \"nested_type_name\": \"{nested}\"}}}}",
                    ty.type_id()
                )
            })
            .collect();
        format!(
            "{{\"type_name\": \"{}\", \"fields\": [{}]}}",
            self.name,
            fields.join(", ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every nested type is defined here, so no hash silently leaves one out.
    #[test]
    fn every_nested_type_is_defined() {
        for def in ALL {
            for (field, ty) in def.fields {
                if let FieldType::Nested(n) = ty {
                    assert!(
                        lookup(n).is_some(),
                        "{}.{field}: {n} is not defined",
                        def.name
                    );
                }
            }
        }
    }

    #[test]
    fn dds_names() {
        assert_eq!(
            POSE_STAMPED.dds_name(),
            "geometry_msgs::msg::dds_::PoseStamped_"
        );
        assert_eq!(CLOCK.dds_name(), "rosgraph_msgs::msg::dds_::Clock_");
    }
}
