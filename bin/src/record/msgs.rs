//! The ROS 2 message types a recording carries: their `ros2msg` schema text (the main
//! definition, then each dependency after a `====` line and `MSG: pkg/Type`, as rosbag2 writes
//! it) and their CDR encoding.
//!
//! Times are [`Stamp`]s (s, ns) on the rig's clock. Lengths are metres, angles radians, pixels
//! in the image's own convention as noted per message.

use std::time::Duration;

use nalgebra::{Isometry3, Vector2};

use super::cdr::CdrWriter;

/// A `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub struct Stamp {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, 0 … 10⁹ − 1.
    pub nanosec: u32,
}

impl Stamp {
    /// From a time since the clock's origin (saturating at i32::MAX s).
    pub fn from_duration(d: Duration) -> Self {
        Self {
            sec: i32::try_from(d.as_secs()).unwrap_or(i32::MAX),
            nanosec: d.subsec_nanos(),
        }
    }

    /// Nanoseconds since the origin, the MCAP log time.
    pub fn nanos(self) -> u64 {
        u64::try_from(self.sec).unwrap_or(0) * 1_000_000_000 + u64::from(self.nanosec)
    }
}

const SEP: &str =
    "================================================================================\n";

fn with_deps(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, def) in deps {
        s.push_str(SEP);
        s.push_str("MSG: ");
        s.push_str(name);
        s.push('\n');
        s.push_str(def);
    }
    s
}

const TIME: (&str, &str) = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");
const HEADER: (&str, &str) = (
    "std_msgs/Header",
    "builtin_interfaces/Time stamp\nstring frame_id\n",
);
const VECTOR3: (&str, &str) = ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n");
const POINT: (&str, &str) = ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n");
const QUATERNION: (&str, &str) = (
    "geometry_msgs/Quaternion",
    "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
);
const TRANSFORM: (&str, &str) = (
    "geometry_msgs/Transform",
    "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
);
const TRANSFORM_STAMPED: (&str, &str) = (
    "geometry_msgs/TransformStamped",
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
);
const ROI: (&str, &str) = (
    "sensor_msgs/RegionOfInterest",
    "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
);
const POINT2: (&str, &str) = ("foxglove_msgs/Point2", "float64 x\nfloat64 y\n");
const COLOR: (&str, &str) = (
    "foxglove_msgs/Color",
    "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n",
);
const CIRCLE: (&str, &str) = (
    "foxglove_msgs/CircleAnnotation",
    "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nfloat64 diameter\n\
     float64 thickness\nfoxglove_msgs/Color fill_color\nfoxglove_msgs/Color outline_color\n",
);
const POINTS_ANNOTATION: (&str, &str) = (
    "foxglove_msgs/PointsAnnotation",
    "uint8 UNKNOWN=0\nuint8 POINTS=1\nuint8 LINE_LOOP=2\nuint8 LINE_STRIP=3\nuint8 LINE_LIST=4\n\
     builtin_interfaces/Time timestamp\nuint8 type\nfoxglove_msgs/Point2[] points\n\
     foxglove_msgs/Color outline_color\nfoxglove_msgs/Color[] outline_colors\n\
     foxglove_msgs/Color fill_color\nfloat64 thickness\n",
);
const TEXT: (&str, &str) = (
    "foxglove_msgs/TextAnnotation",
    "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nstring text\n\
     float64 font_size\nfoxglove_msgs/Color text_color\nfoxglove_msgs/Color background_color\n",
);

/// One message type: its name (`pkg/msg/Type`) and `ros2msg` schema text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MsgType {
    /// `sensor_msgs/msg/JointState`.
    JointState,
    /// `sensor_msgs/msg/CompressedImage`.
    CompressedImage,
    /// `sensor_msgs/msg/CameraInfo`.
    CameraInfo,
    /// `tf2_msgs/msg/TFMessage`.
    TfMessage,
    /// `foxglove_msgs/msg/ImageAnnotations`.
    ImageAnnotations,
    /// `hips_msgs/msg/ApproachEstimate` (this project's own).
    ApproachEstimate,
}

impl MsgType {
    /// The schema name.
    pub fn name(self) -> &'static str {
        match self {
            MsgType::JointState => "sensor_msgs/msg/JointState",
            MsgType::CompressedImage => "sensor_msgs/msg/CompressedImage",
            MsgType::CameraInfo => "sensor_msgs/msg/CameraInfo",
            MsgType::TfMessage => "tf2_msgs/msg/TFMessage",
            MsgType::ImageAnnotations => "foxglove_msgs/msg/ImageAnnotations",
            MsgType::ApproachEstimate => "hips_msgs/msg/ApproachEstimate",
        }
    }

    /// The `ros2msg` schema text (concatenated definitions).
    pub fn schema(self) -> String {
        match self {
            MsgType::JointState => with_deps(
                "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n\
                 float64[] effort\n",
                &[HEADER, TIME],
            ),
            MsgType::CompressedImage => with_deps(
                "std_msgs/Header header\nstring format\nuint8[] data\n",
                &[HEADER, TIME],
            ),
            MsgType::CameraInfo => with_deps(
                "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n\
                 float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n\
                 uint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
                &[HEADER, TIME, ROI],
            ),
            MsgType::TfMessage => with_deps(
                "geometry_msgs/TransformStamped[] transforms\n",
                &[
                    TRANSFORM_STAMPED,
                    HEADER,
                    TIME,
                    TRANSFORM,
                    VECTOR3,
                    QUATERNION,
                ],
            ),
            MsgType::ImageAnnotations => with_deps(
                "foxglove_msgs/CircleAnnotation[] circles\nfoxglove_msgs/PointsAnnotation[] points\n\
                 foxglove_msgs/TextAnnotation[] texts\n",
                &[CIRCLE, TIME, POINT2, COLOR, POINTS_ANNOTATION, TEXT],
            ),
            MsgType::ApproachEstimate => with_deps(
                "# One step of an On-Line HIPS approach (hips): the target estimate after the \
                 refit\n# and its predicted precision. World frame = the arm's base frame, metres.\n\
                 std_msgs/Header header\nuint32 step\ngeometry_msgs/Point target\n\
                 float64 target_change_m\n\
                 # predicted covariance of the target (m^2, row-major); all NaN when unknown\n\
                 float64[9] covariance\n\
                 # sqrt(trace covariance) (mm); NaN when unknown\nfloat64 precision_rss_mm\n\
                 # RMS of the refit, left and right (px); NaN where not refitted\n\
                 float64[2] rms_px\n\
                 # the target mapped into the images, left u v, right u v (px, hips convention)\n\
                 float64[4] target_px\n",
                &[HEADER, TIME, POINT],
            ),
        }
    }
}

fn header(w: &mut CdrWriter, stamp: Stamp, frame_id: &str) {
    w.i32(stamp.sec).u32(stamp.nanosec).string(frame_id);
}

/// `sensor_msgs/msg/JointState` with positions only (rad).
pub fn joint_state(stamp: Stamp, names: &[String], position_rad: &[f64]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, stamp, "");
    w.string_seq(names)
        .f64_seq(position_rad)
        .f64_seq(&[])
        .f64_seq(&[]);
    w.into_bytes()
}

/// `sensor_msgs/msg/CompressedImage` (`format` "png" or "jpeg").
pub fn compressed_image(stamp: Stamp, frame_id: &str, format: &str, data: &[u8]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, stamp, frame_id);
    w.string(format).bytes(data);
    w.into_bytes()
}

/// What a `sensor_msgs/msg/CameraInfo` carries: size, plumb_bob `d`, `k`, `p` (px).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// `[k1, k2, p1, p2, k3]`.
    pub d: [f64; 5],
    /// `[fx, fy, cx, cy]` (px, ROS convention: (0,0) the centre of the top-left pixel, as hips).
    pub k: [f64; 4],
}

/// `sensor_msgs/msg/CameraInfo` (plumb_bob, identity rectification, monocular P).
pub fn camera_info(stamp: Stamp, frame_id: &str, c: &CameraInfo) -> Vec<u8> {
    let [fx, fy, cx, cy] = c.k;
    let mut w = CdrWriter::new();
    header(&mut w, stamp, frame_id);
    w.u32(c.height)
        .u32(c.width)
        .string("plumb_bob")
        .f64_seq(&c.d)
        .f64_array(&[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0])
        .f64_array(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
        .f64_array(&[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])
        .u32(0)
        .u32(0);
    w.u32(0).u32(0).u32(0).u32(0).bool(false);
    w.into_bytes()
}

/// One transform: `parent_from_child` with the child frame's name.
#[derive(Debug, Clone, PartialEq)]
pub struct Tf {
    /// Parent frame id.
    pub parent: String,
    /// Child frame id.
    pub child: String,
    /// The child frame in the parent frame (m).
    pub parent_from_child: Isometry3<f64>,
}

/// `tf2_msgs/msg/TFMessage`.
pub fn tf_message(stamp: Stamp, transforms: &[Tf]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.seq_len(transforms.len());
    for t in transforms {
        header(&mut w, stamp, &t.parent);
        w.string(&t.child);
        let p = t.parent_from_child.translation.vector;
        let q = t.parent_from_child.rotation;
        w.f64(p.x).f64(p.y).f64(p.z);
        w.f64(q.i).f64(q.j).f64(q.k).f64(q.w);
    }
    w.into_bytes()
}

/// A detection drawn on an image: the tag's corners (if any) and its centre, in hips pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Annotation {
    /// Corners (px), drawn as a closed outline.
    pub corners: Option<[Vector2<f64>; 4]>,
    /// Centre (px), drawn as a point.
    pub centre: Vector2<f64>,
}

fn point2(w: &mut CdrWriter, q: &Vector2<f64>) {
    // Foxglove's image coordinates put (0,0) at the top-left corner of the top-left pixel.
    w.f64(q.x + 0.5).f64(q.y + 0.5);
}

fn color(w: &mut CdrWriter, rgba: [f64; 4]) {
    w.f64_array(&rgba);
}

/// `foxglove_msgs/msg/ImageAnnotations`: per detection a green LINE_LOOP of the corners and a
/// red point at the centre; an empty message clears the image.
pub fn image_annotations(stamp: Stamp, detections: &[Annotation]) -> Vec<u8> {
    let green = [0.1, 0.9, 0.2, 1.0];
    let red = [1.0, 0.1, 0.1, 1.0];
    let mut points: Vec<(u8, Vec<Vector2<f64>>, [f64; 4])> = Vec::new();
    for d in detections {
        if let Some(c) = &d.corners {
            points.push((2, c.to_vec(), green));
        }
        points.push((1, vec![d.centre], red));
    }
    let mut w = CdrWriter::new();
    w.seq_len(0);
    w.seq_len(points.len());
    for (kind, pts, c) in &points {
        w.i32(stamp.sec).u32(stamp.nanosec);
        w.u8(*kind);
        w.seq_len(pts.len());
        for q in pts {
            point2(&mut w, q);
        }
        color(&mut w, *c);
        w.seq_len(0);
        color(&mut w, [0.0; 4]);
        w.f64(2.0);
    }
    w.seq_len(0);
    w.into_bytes()
}

/// One approach step for `hips_msgs/msg/ApproachEstimate`.
#[derive(Debug, Clone, PartialEq)]
pub struct ApproachEstimate {
    /// Step number j (1 … N).
    pub step: u32,
    /// Target estimate (m, world).
    pub target_m: [f64; 3],
    /// How far the estimate moved in this step (m).
    pub target_change_m: f64,
    /// Predicted covariance (m², row-major), NaN when unknown.
    pub covariance_m2: [f64; 9],
    /// √trace of it (mm), NaN when unknown.
    pub precision_rss_mm: f64,
    /// Refit RMS, left and right (px), NaN where not refitted.
    pub rms_px: [f64; 2],
    /// The target in the images: left u, v, right u, v (px).
    pub target_px: [f64; 4],
}

/// `hips_msgs/msg/ApproachEstimate` (frame `base`).
pub fn approach_estimate(stamp: Stamp, e: &ApproachEstimate) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, stamp, super::BASE_FRAME);
    w.u32(e.step)
        .f64_array(&e.target_m)
        .f64(e.target_change_m)
        .f64_array(&e.covariance_m2)
        .f64(e.precision_rss_mm)
        .f64_array(&e.rms_px)
        .f64_array(&e.target_px);
    w.into_bytes()
}
