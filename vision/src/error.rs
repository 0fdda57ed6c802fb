//! The one error type of the `vision` crate.

use thiserror::Error;

/// Everything that can go wrong in a tracker or the stereo correlator. Modules add their
/// variants here.
#[derive(Debug, Error)]
pub enum VisionError {
    /// The followed fiducial was found more than once in one image.
    #[error("ambiguous: {count} detections of the followed fiducial {what}")]
    Ambiguous {
        /// How many were found.
        count: usize,
        /// Which fiducial (e.g. `tag36h11 id 3`).
        what: String,
    },
    /// A tracker setting is out of its valid range (or NaN/infinite).
    #[error("invalid tracker setting `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// The setting's name, as in the config struct.
        field: &'static str,
        /// The offending value, printed.
        value: String,
        /// What the valid range is.
        reason: &'static str,
    },
    /// The image cannot be searched (empty, or too large for the C library's `int` sizes).
    #[error("unusable image {width}x{height} px: {reason}")]
    BadImage {
        /// Image width (px).
        width: u32,
        /// Image height (px).
        height: u32,
        /// Why it is refused.
        reason: &'static str,
    },
    /// A predicted location was NaN or infinite.
    #[error("predicted pixel ({x}, {y}) is not finite")]
    NonFinitePrediction {
        /// Predicted x (px).
        x: f64,
        /// Predicted y (px).
        y: f64,
    },
    /// A tag family name that the AprilTag library does not have.
    #[error("unknown AprilTag family `{name}` (known: {known})")]
    UnknownFamily {
        /// The name given.
        name: String,
        /// The names accepted, comma-separated.
        known: String,
    },
    /// A tag id past the end of its family.
    #[error("tag id {id} is not in family {family}, which has ids 0..{count}")]
    TagIdOutOfRange {
        /// Family name.
        family: String,
        /// The id asked for.
        id: u32,
        /// Number of codes in the family.
        count: u32,
    },
    /// The AprilTag C library failed (returned NULL) in the named call.
    #[error("AprilTag C library call `{call}` failed")]
    Library {
        /// The C function that failed.
        call: &'static str,
    },
    /// A camera model could not project or unproject for the stereo search.
    #[error("{which} camera model: {source}")]
    Camera {
        /// `left` or `right`.
        which: &'static str,
        /// The model's error.
        #[source]
        source: hips::HipsError,
    },
    /// The correlation patch around the left pixel leaves the left image.
    #[error("left pixel ({}, {}): the {}-px half patch leaves the image", left_px[0], left_px[1], half_px)]
    PatchOutside {
        /// Left pixel (px).
        left_px: [f64; 2],
        /// Patch half side (px).
        half_px: u32,
    },
    /// The left patch is too flat to correlate.
    #[error("left pixel ({}, {}): no texture (patch std {std:.2} < {min} grey levels)", left_px[0], left_px[1])]
    NoTexture {
        /// Left pixel (px).
        left_px: [f64; 2],
        /// Standard deviation of the patch (grey levels).
        std: f64,
        /// Threshold.
        min: f64,
    },
    /// No point of the depth range projects inside the right image with a whole patch.
    #[error("left pixel ({}, {}): its epipolar curve for depths {near}..{far} misses the right image", left_px[0], left_px[1])]
    NoEpipolarCurve {
        /// Left pixel (px).
        left_px: [f64; 2],
        /// Nearest depth searched (world units).
        near: f64,
        /// Farthest depth searched (world units).
        far: f64,
    },
    /// The best correlation is too low.
    #[error("left pixel ({}, {}): weak match (NCC {score:.3} < {min})", left_px[0], left_px[1])]
    WeakMatch {
        /// Left pixel (px).
        left_px: [f64; 2],
        /// Best NCC.
        score: f64,
        /// Threshold.
        min: f64,
    },
    /// Another, distant position along the curve correlates nearly as well (repeated texture).
    #[error("left pixel ({}, {}): repeated match (NCC {best:.3} vs {second:.3} elsewhere on the curve; need a gap of {min_gap})", left_px[0], left_px[1])]
    RepeatedMatch {
        /// Left pixel (px).
        left_px: [f64; 2],
        /// Best NCC.
        best: f64,
        /// Second peak's NCC.
        second: f64,
        /// Required gap.
        min_gap: f64,
    },
}
