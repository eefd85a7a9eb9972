//! The ROS 2 messages a run is published as: serde structs laid out field by field as their
//! `.msg` files (so that CDR, which has no field names, encodes them as ROS 2 does), each with its
//! type name, its `ros2msg` definition (the message and every type it uses, as rosbag2 embeds
//! it in a bag's schema) and its REP 2011 type hash (`RIHS01_...`, which rmw_zenoh puts in key
//! expressions and rosbag2 in a channel's metadata).

use serde::Serialize;

/// A ROS 2 message type: its name, its definition and its type hash.
pub trait RosMessage: Serialize {
    /// `package/msg/Type`.
    const NAME: &'static str;
    /// The definition in rosbag2's `ros2msg` schema encoding: the type's fields, then each
    /// type it uses after a line of 80 `=` and `MSG: package/Type`.
    fn definition() -> String;
    /// The REP 2011 type hash of the type's definition in ROS 2 Jazzy (`RIHS01_` and the
    /// SHA-256 of its type description). The tests check each against `rosbags`' own.
    const HASH: &'static str;
}

/// ROS 2 message definitions, by name (without `/msg/`).
mod defs {
    pub(super) const TIME: (&str, &str) =
        ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");
    pub(super) const HEADER: (&str, &str) = (
        "std_msgs/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    );
    pub(super) const POINT: (&str, &str) =
        ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n");
    pub(super) const QUATERNION: (&str, &str) = (
        "geometry_msgs/Quaternion",
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    );
    pub(super) const POSE: (&str, &str) = (
        "geometry_msgs/Pose",
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    );
    pub(super) const VECTOR3: (&str, &str) =
        ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n");
    pub(super) const TRANSFORM: (&str, &str) = (
        "geometry_msgs/Transform",
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    );
    pub(super) const TRANSFORM_STAMPED: (&str, &str) = (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
    );
    pub(super) const KEY_VALUE: (&str, &str) =
        ("diagnostic_msgs/KeyValue", "string key\nstring value\n");
    pub(super) const DIAGNOSTIC_STATUS: (&str, &str) = (
        "diagnostic_msgs/DiagnosticStatus",
        "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\nstring hardware_id\ndiagnostic_msgs/KeyValue[] values\n",
    );
}

/// The `ros2msg` text of a message with body `body` that uses the types `deps` (every one,
/// nested ones included).
fn definition(body: &str, deps: &[(&str, &str)]) -> String {
    let mut out = body.to_owned();
    for (name, text) in deps {
        out.push_str(&"=".repeat(80));
        out.push_str("\nMSG: ");
        out.push_str(name);
        out.push('\n');
        out.push_str(text);
    }
    out
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, `0..1e9`.
    pub nanosec: u32,
}

impl Time {
    /// The time `t` seconds after the epoch (the run's start: simulated time), clamped to
    /// what the message can hold.
    pub fn from_secs(t: f64) -> Self {
        let ns = Self::nanos(t);
        Self {
            sec: i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// `t` seconds in whole nanoseconds (0 for a negative or non-finite `t`).
    pub fn nanos(t: f64) -> u64 {
        if t.is_finite() && t > 0.0 {
            (t * 1e9).round() as u64
        } else {
            0
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Header {
    /// When the data was true (simulated seconds of the run).
    pub stamp: Time,
    /// The frame the data is in (`world`, `agent_K`).
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point {
    /// Metres.
    pub x: f64,
    /// Metres.
    pub y: f64,
    /// Metres.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// No rotation: every drone's frame is aligned with the world (heading is known).
    pub const IDENTITY: Self = Self {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// The position.
    pub position: Point,
    /// The orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// A pose at `[x, y]` on the plane `z = 0`, aligned with the world.
    pub fn planar(p: [f64; 2]) -> Self {
        Self {
            position: Point {
                x: p[0],
                y: p[1],
                z: 0.0,
            },
            orientation: Quaternion::IDENTITY,
        }
    }
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseStamped {
    /// Time and frame.
    pub header: Header,
    /// The pose in that frame.
    pub pose: Pose,
}

impl RosMessage for PoseStamped {
    const NAME: &'static str = "geometry_msgs/msg/PoseStamped";
    const HASH: &'static str =
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8";
    fn definition() -> String {
        use defs::*;
        definition(
            "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
            &[HEADER, TIME, POSE, POINT, QUATERNION],
        )
    }
}

/// `geometry_msgs/msg/PoseArray`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseArray {
    /// Time and frame.
    pub header: Header,
    /// The poses.
    pub poses: Vec<Pose>,
}

impl RosMessage for PoseArray {
    const NAME: &'static str = "geometry_msgs/msg/PoseArray";
    const HASH: &'static str =
        "RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0";
    fn definition() -> String {
        use defs::*;
        definition(
            "std_msgs/Header header\ngeometry_msgs/Pose[] poses\n",
            &[HEADER, TIME, POSE, POINT, QUATERNION],
        )
    }
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Transform {
    /// The translation, metres.
    pub translation: Vector3,
    /// The rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TransformStamped {
    /// Time and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child frame's pose in the parent's.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl RosMessage for TfMessage {
    const NAME: &'static str = "tf2_msgs/msg/TFMessage";
    const HASH: &'static str =
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087";
    fn definition() -> String {
        use defs::*;
        definition(
            "geometry_msgs/TransformStamped[] transforms\n",
            &[
                TRANSFORM_STAMPED,
                HEADER,
                TIME,
                TRANSFORM,
                VECTOR3,
                QUATERNION,
            ],
        )
    }
}

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeyValue {
    /// The key.
    pub key: String,
    /// The value, as text.
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DiagnosticStatus {
    /// `OK` 0, `WARN` 1, `ERROR` 2, `STALE` 3.
    pub level: u8,
    /// What it is about (`swarm`, `agent_K`).
    pub name: String,
    /// A sentence.
    pub message: String,
    /// The drone (`agent_K`), or the run id for the swarm.
    pub hardware_id: String,
    /// The values.
    pub values: Vec<KeyValue>,
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DiagnosticArray {
    /// Time and frame.
    pub header: Header,
    /// One status each.
    pub status: Vec<DiagnosticStatus>,
}

impl RosMessage for DiagnosticArray {
    const NAME: &'static str = "diagnostic_msgs/msg/DiagnosticArray";
    const HASH: &'static str =
        "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e";
    fn definition() -> String {
        use defs::*;
        definition(
            "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n",
            &[HEADER, TIME, DIAGNOSTIC_STATUS, KEY_VALUE],
        )
    }
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompressedImage {
    /// Time and the camera's frame.
    pub header: Header,
    /// `png`.
    pub format: String,
    /// The encoded image.
    #[serde(with = "bytes")]
    pub data: Vec<u8>,
}

/// `uint8[]` as one length and the bytes (serde's sequence of `u8` is the same on the wire,
/// one call per byte).
mod bytes {
    pub(super) fn serialize<S: serde::Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }
}

impl RosMessage for CompressedImage {
    const NAME: &'static str = "sensor_msgs/msg/CompressedImage";
    const HASH: &'static str =
        "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a";
    fn definition() -> String {
        use defs::*;
        definition(
            "std_msgs/Header header\nstring format\nuint8[] data\n",
            &[HEADER, TIME],
        )
    }
}

/// A message in CDR as ROS 2 sends it: the little-endian encapsulation header `00 01 00 00`,
/// then the fields aligned to their size from there.
pub fn to_cdr<M: RosMessage>(msg: &M) -> Vec<u8> {
    // Serialising a struct of numbers, strings and sequences into a Vec cannot fail: the only
    // errors of the serializer are I/O errors of the writer and sizes beyond the limit.
    cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_stamped_is_the_encapsulation_header_then_aligned_fields() {
        let m = PoseStamped {
            header: Header {
                stamp: Time { sec: 2, nanosec: 5 },
                frame_id: "world".into(),
            },
            pose: Pose::planar([1.5, -2.0]),
        };
        let b = to_cdr(&m);
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(i32::from_le_bytes(b[4..8].try_into().expect("4")), 2);
        assert_eq!(u32::from_le_bytes(b[8..12].try_into().expect("4")), 5);
        // "world" and its NUL, counted in the length.
        assert_eq!(u32::from_le_bytes(b[12..16].try_into().expect("4")), 6);
        assert_eq!(&b[16..22], b"world\0");
        // The first float64 is aligned to 8 from the start of the body (byte 4): 22 -> 28.
        assert_eq!(f64::from_le_bytes(b[28..36].try_into().expect("8")), 1.5);
        assert_eq!(b.len(), 4 + 24 + 7 * 8);
    }

    #[test]
    fn time_splits_seconds_and_nanoseconds() {
        assert_eq!(
            Time::from_secs(1.25),
            Time {
                sec: 1,
                nanosec: 250_000_000
            }
        );
        assert_eq!(Time::from_secs(-1.0), Time { sec: 0, nanosec: 0 });
        assert_eq!(Time::from_secs(f64::NAN), Time { sec: 0, nanosec: 0 });
    }

    #[test]
    fn a_definition_lists_its_dependencies_after_separators() {
        let d = PoseStamped::definition();
        assert!(d.starts_with("std_msgs/Header header\n"));
        assert!(d.contains(&format!(
            "{}\nMSG: geometry_msgs/Quaternion\n",
            "=".repeat(80)
        )));
    }
}
