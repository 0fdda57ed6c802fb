//! The AprilTag tracker: the AprilTag 3 C library behind [`FiducialTracker`].

use std::mem::ManuallyDrop;

use apriltag_sys as sys;
use hips::hardware::{Detection, FiducialTracker};
use image::GrayImage;
use nalgebra::Vector2;
use tracing::debug;

use super::family::{RawFamily, TagFamily};
use super::region::{longest_side_px, Region};
use crate::VisionError;

/// Offset of the C library's pixel coordinates relative to the project's: the library puts
/// the centre of pixel (0, 0) at (0.5, 0.5), the project at (0, 0)
/// (`docs/conventions.md`, camera-model spec §1). Project px = library px − this.
pub const LIBRARY_PIXEL_OFFSET_PX: f64 = 0.5;

/// Row alignment (bytes) of the buffer handed to the library, as its own `image_u8_create`.
const STRIDE_ALIGNMENT: usize = 96;

/// Settings of an [`AprilTagTracker`].
#[derive(Debug, Clone, PartialEq)]
pub struct AprilTagConfig {
    /// The tag family to look for.
    pub family: TagFamily,
    /// The id of the tag on the end effector (the one [`FiducialTracker::find`] follows).
    pub follow_id: u32,
    /// Quad detection runs on an image decimated by this factor (≥ 1; 1 = full resolution).
    /// Decoding and edge refinement always use the full image. Default 1: with 2 the C
    /// library (3.3) leaves a bias of about +0.1 px in x and y on the centre even with
    /// `refine_edges` (measured on rendered tags, see `tests/apriltag.rs`); 2 is ~2–4× faster.
    pub decimation: f32,
    /// Worker threads of the C library (≥ 1).
    pub threads: u8,
    /// Snap the quad edges to strong gradients in the full-resolution image
    /// (`refine_edges`). Needed for sub-pixel corners when `decimation > 1`.
    pub refine_edges: bool,
    /// Standard deviation (px) of the Gaussian blur applied before quad detection
    /// (`quad_sigma`; 0 = none, ~0.8 helps very noisy images).
    pub sigma_px: f32,
    /// Sharpening of the decoded bit samples (`decode_sharpening`, library default 0.25).
    pub decode_sharpening: f64,
    /// Bits the library tries to correct when decoding (0..=3). Larger values use much more
    /// memory for the big families; 2 is the library's usual choice for tag36h11.
    pub decode_hamming: u8,
    /// Largest Hamming distance (corrected bits) accepted; decodes with more are rejected.
    pub max_hamming: u8,
    /// Smallest decision margin accepted (the library's confidence: mean distance of the
    /// bit samples from the black/white threshold, in grey levels).
    pub min_margin: f64,
    /// Half the side (px) of the square crop around `predicted_px` that
    /// [`FiducialTracker::find`] searches first; the whole image is searched only when the
    /// followed tag is not found there. 0 = always the whole image. The crop's corner is
    /// aligned to 8 px so the library's 4 px threshold tiles and decimation see the same pixel
    /// grid as in the whole image. Inside the crop a second tag with the followed id outside
    /// it is not seen (no [`VisionError::Ambiguous`] for it).
    pub roi_half_size_px: u32,
    /// On a miss in the crop (or a prediction outside the image), the whole image is first
    /// searched at this decimation, a quarter of the work at 2, when the last tag followed was
    /// at least [`LOCATE_MIN_SIDE_PX`] on a side; a tag found there is measured again in a
    /// full-resolution crop around it, and none found is a miss. 1 = the whole image at full
    /// resolution (and always so before a first tag, or after a smaller one).
    pub locate_decimation: f32,
}

/// The smallest tag side (px, at full resolution) the decimated whole-image search is trusted
/// with: 16 px at decimation 2.
pub const LOCATE_MIN_SIDE_PX: f64 = 32.0;

impl Default for AprilTagConfig {
    fn default() -> Self {
        AprilTagConfig {
            family: TagFamily::Tag36h11,
            follow_id: 0,
            decimation: 1.0,
            threads: 1,
            refine_edges: true,
            sigma_px: 0.0,
            decode_sharpening: 0.25,
            decode_hamming: 2,
            max_hamming: 1,
            min_margin: 30.0,
            roi_half_size_px: 0,
            locate_decimation: 2.0,
        }
    }
}

impl AprilTagConfig {
    /// Check every setting; NaN and infinity are refused.
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad = |field, value: String, reason| VisionError::InvalidConfig {
            field,
            value,
            reason,
        };
        if !(self.decimation.is_finite() && self.decimation >= 1.0) {
            return Err(bad(
                "decimation",
                self.decimation.to_string(),
                "must be a finite number >= 1",
            ));
        }
        if !(self.locate_decimation.is_finite() && self.locate_decimation >= 1.0) {
            return Err(bad(
                "locate_decimation",
                self.locate_decimation.to_string(),
                "must be at least 1",
            ));
        }
        if self.threads == 0 {
            return Err(bad("threads", "0".into(), "must be at least 1"));
        }
        if !(self.sigma_px.is_finite() && self.sigma_px >= 0.0) {
            return Err(bad(
                "sigma_px",
                self.sigma_px.to_string(),
                "must be a finite number >= 0",
            ));
        }
        if !(self.decode_sharpening.is_finite() && self.decode_sharpening >= 0.0) {
            return Err(bad(
                "decode_sharpening",
                self.decode_sharpening.to_string(),
                "must be a finite number >= 0",
            ));
        }
        if self.decode_hamming > 3 {
            return Err(bad(
                "decode_hamming",
                self.decode_hamming.to_string(),
                "the library corrects at most 3 bits",
            ));
        }
        if self.max_hamming > self.decode_hamming {
            return Err(bad(
                "max_hamming",
                self.max_hamming.to_string(),
                "must not exceed decode_hamming (the library never returns more)",
            ));
        }
        if !self.min_margin.is_finite() {
            return Err(bad(
                "min_margin",
                self.min_margin.to_string(),
                "must be finite",
            ));
        }
        let count = self.family.code_count()?;
        if self.follow_id >= count {
            return Err(VisionError::TagIdOutOfRange {
                family: self.family.name().to_string(),
                id: self.follow_id,
                count,
            });
        }
        Ok(())
    }
}

/// Why a decoded tag was not accepted.
#[derive(Debug, Clone, PartialEq)]
pub enum TagRejection {
    /// Decision margin below [`AprilTagConfig::min_margin`].
    LowMargin {
        /// Tag id decoded.
        id: u32,
        /// Its decision margin.
        margin: f64,
        /// The threshold.
        min: f64,
    },
    /// More corrected bits than [`AprilTagConfig::max_hamming`].
    Hamming {
        /// Tag id decoded.
        id: u32,
        /// Bits corrected.
        hamming: u32,
        /// The threshold.
        max: u32,
    },
}

/// What the last search saw: raw decodes, accepted tags, and why the others were rejected.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TagStats {
    /// Tags the library decoded (any id).
    pub decoded: usize,
    /// Tags accepted (any id).
    pub accepted: usize,
    /// Accepted tags with the followed id (set by [`FiducialTracker::find`] only).
    pub followed: usize,
    /// One entry per rejected decode.
    pub rejected: Vec<TagRejection>,
    /// Whether the followed tag was found in the crop around the prediction (set by
    /// [`FiducialTracker::find`] only; `false` when the whole image was searched).
    pub searched_roi: bool,
    /// Whether the whole image was searched decimated
    /// ([`AprilTagConfig::locate_decimation`]; set by [`FiducialTracker::find`] only).
    pub located_decimated: bool,
}

/// The C detector with its family; drops the detector before the family it points to.
struct LibDetector {
    detector: ManuallyDrop<::apriltag::Detector>,
    family: ManuallyDrop<RawFamily>,
}

impl Drop for LibDetector {
    fn drop(&mut self) {
        // SAFETY: each field is dropped exactly once, the detector first since it refers to
        // the family.
        unsafe {
            ManuallyDrop::drop(&mut self.detector);
            ManuallyDrop::drop(&mut self.family);
        }
    }
}

/// One camera's search: the C detector, its reused image and what it last saw.
struct Search {
    config: AprilTagConfig,
    lib: LibDetector,
    /// Reused library image, reallocated only when the frame size changes.
    buffer: Option<::apriltag::Image>,
    stats: TagStats,
    /// Longest side (px) of the followed tag when last found in this camera, 0 before.
    last_side_px: f64,
}

// SAFETY: a `Search` owns its detector, the family that detector points to, and its image
// buffer, none shared with another `Search`; the C library keeps no global mutable state
// between detectors (each has its own worker pool). `find_pair` hands each of the two
// searches to one thread for the length of a call, never one to two threads.
unsafe impl Send for Search {}

/// Finds AprilTags with the C library; follows one id for [`FiducialTracker`].
///
/// Output pixels are in the project's convention (the library's +0.5 is removed). With
/// [`AprilTagConfig::roi_half_size_px`] > 0, `find` searches a crop around `predicted_px`
/// first and the whole image only on a miss ([`TagStats::searched_roi`]). Corners come in the library's
/// order: bottom-left, bottom-right, top-right, top-left of the upright tag bitmap
/// (counter-clockwise when viewed with y up; checked in `tests/apriltag.rs`). On noisy images
/// set `sigma_px` ≈ 0.8: the library's local threshold otherwise turns noise into many small
/// clusters, which costs time.
pub struct AprilTagTracker {
    /// The left camera's search (also `find` and `detect_all`'s), then the right's.
    sides: [Search; 2],
}

impl std::fmt::Debug for AprilTagTracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AprilTagTracker")
            .field("config", &self.sides[0].config)
            .field("stats", &[&self.sides[0].stats, &self.sides[1].stats])
            .finish_non_exhaustive()
    }
}

impl AprilTagTracker {
    /// A tracker with these settings (validated): one C detector per camera.
    pub fn new(config: AprilTagConfig) -> Result<Self, VisionError> {
        config.validate()?;
        Ok(Self {
            sides: [Search::new(config.clone())?, Search::new(config)?],
        })
    }

    /// The settings in use.
    pub fn config(&self) -> &AprilTagConfig {
        &self.sides[0].config
    }

    /// What the last call of [`AprilTagTracker::detect_all`] or `find` saw (in `find_pair`,
    /// the left image's search).
    pub fn last_stats(&self) -> &TagStats {
        &self.sides[0].stats
    }

    /// What the last `find_pair` saw in the left and the right image.
    pub fn last_pair_stats(&self) -> [&TagStats; 2] {
        [&self.sides[0].stats, &self.sides[1].stats]
    }

    /// Every accepted tag in `image` (any id), in the project's pixel convention. Rejections
    /// are logged at debug level and recorded in [`AprilTagTracker::last_stats`].
    pub fn detect_all(&mut self, image: &GrayImage) -> Result<Vec<Detection>, VisionError> {
        self.sides[0].detect_all(image)
    }
}

impl FiducialTracker for AprilTagTracker {
    type Error = VisionError;

    /// The followed tag (`follow_id`), `None` when it is not seen with enough confidence,
    /// [`VisionError::Ambiguous`] when it is seen twice. With
    /// [`AprilTagConfig::roi_half_size_px`] > 0 and a prediction inside the image, the crop
    /// around `predicted_px` is searched first; then the whole image, decimated first when the
    /// last tag was large enough ([`AprilTagConfig::locate_decimation`]). Inside the crop, and
    /// in the decimated search, a second tag with the followed id is ambiguous only if seen.
    fn find(
        &mut self,
        image: &GrayImage,
        predicted_px: Option<Vector2<f64>>,
    ) -> Result<Option<Detection>, Self::Error> {
        self.sides[0].find(image, predicted_px)
    }

    /// `find` in both images at once, the right image's search on a second thread with its
    /// own detector: each camera's search keeps its own last tag size (which decides the
    /// decimated whole-image search).
    fn find_pair(
        &mut self,
        images: [&GrayImage; 2],
        predicted_px: [Option<Vector2<f64>>; 2],
    ) -> [Result<Option<Detection>, Self::Error>; 2] {
        let [left, right] = &mut self.sides;
        std::thread::scope(|scope| {
            let other = scope.spawn(|| right.find(images[1], predicted_px[1]));
            let first = left.find(images[0], predicted_px[0]);
            let second = other.join().unwrap_or_else(|_| {
                Err(VisionError::Library {
                    call: "apriltag_detector_detect (right image thread)",
                })
            });
            [first, second]
        })
    }
}

impl Search {
    /// One camera's search with these (validated) settings.
    fn new(config: AprilTagConfig) -> Result<Self, VisionError> {
        let family = config.family.create_raw()?;
        // SAFETY: `apriltag_detector_create` returns a calloc'ed detector or NULL (checked).
        let ptr = unsafe { sys::apriltag_detector_create() };
        if ptr.is_null() {
            return Err(VisionError::Library {
                call: "apriltag_detector_create",
            });
        }
        // SAFETY: valid detector and family; the family outlives the detector (LibDetector).
        unsafe {
            sys::apriltag_detector_add_family_bits(
                ptr,
                family.ptr,
                i32::from(config.decode_hamming),
            );
        }
        // SAFETY: `ptr` came from `apriltag_detector_create`; the Detector now owns it.
        let mut detector = unsafe { ::apriltag::Detector::from_raw(ptr) };
        detector.set_decimation(config.decimation);
        detector.set_thread_number(config.threads);
        detector.set_refine_edges(config.refine_edges);
        detector.set_sigma(config.sigma_px);
        detector.set_shapening(config.decode_sharpening);
        Ok(Search {
            config,
            lib: LibDetector {
                detector: ManuallyDrop::new(detector),
                family: ManuallyDrop::new(family),
            },
            buffer: None,
            stats: TagStats::default(),
            last_side_px: 0.0,
        })
    }

    /// Copy the region `roi` of `image` into the reused library buffer (allocating only on a
    /// size change).
    fn load(&mut self, image: &GrayImage, roi: Region) -> Result<(), VisionError> {
        let (iw, ih) = image.dimensions();
        if iw == 0 || ih == 0 {
            return Err(VisionError::BadImage {
                width: iw,
                height: ih,
                reason: "empty image",
            });
        }
        let (w, h) = (roi.width, roi.height);
        if w == 0 || h == 0 {
            return Err(VisionError::BadImage {
                width: w,
                height: h,
                reason: "empty image",
            });
        }
        if w > 1 << 15 || h > 1 << 15 {
            return Err(VisionError::BadImage {
                width: w,
                height: h,
                reason: "larger than 32768 px on a side",
            });
        }
        let fits = self
            .buffer
            .as_ref()
            .is_some_and(|b| b.width() == w as usize && b.height() == h as usize);
        if !fits {
            self.buffer = None;
            let b =
                ::apriltag::Image::zeros_with_alignment(w as usize, h as usize, STRIDE_ALIGNMENT)
                    .map_err(|_| VisionError::Library {
                    call: "image_u8_create_alignment",
                })?;
            self.buffer = Some(b);
        }
        let buf = self.buffer.as_mut().ok_or(VisionError::Library {
            call: "image_u8_create_alignment",
        })?;
        let stride = buf.stride();
        let src = image.as_raw();
        let (iw, x0, y0, w) = (iw as usize, roi.x0 as usize, roi.y0 as usize, w as usize);
        for (dst_row, src_row) in buf
            .as_slice_mut()
            .chunks_exact_mut(stride)
            .zip(src.chunks_exact(iw).skip(y0).take(h as usize))
        {
            dst_row[..w].copy_from_slice(&src_row[x0..x0 + w]);
        }
        Ok(())
    }

    /// Every accepted tag in `image` (any id), in the project's pixel convention.
    fn detect_all(&mut self, image: &GrayImage) -> Result<Vec<Detection>, VisionError> {
        let whole = Region::whole(image);
        self.detect_in(image, whole)
    }

    /// Every accepted tag inside `roi` of `image`, in the image's pixel coordinates.
    fn detect_in(&mut self, image: &GrayImage, roi: Region) -> Result<Vec<Detection>, VisionError> {
        self.load(image, roi)?;
        let buf = self.buffer.as_ref().ok_or(VisionError::Library {
            call: "image_u8_create_alignment",
        })?;
        let raw = self.lib.detector.detect(buf);
        let mut stats = TagStats {
            decoded: raw.len(),
            ..TagStats::default()
        };
        let mut out = Vec::with_capacity(raw.len());
        for d in &raw {
            let id = d.id() as u32;
            let hamming = d.hamming() as u32;
            let margin = f64::from(d.decision_margin());
            if hamming > u32::from(self.config.max_hamming) {
                debug!(
                    family = %self.config.family,
                    id, hamming, max = self.config.max_hamming,
                    "tag rejected: too many corrected bits"
                );
                stats.rejected.push(TagRejection::Hamming {
                    id,
                    hamming,
                    max: u32::from(self.config.max_hamming),
                });
                continue;
            }
            if margin < self.config.min_margin {
                debug!(
                    family = %self.config.family,
                    id, margin, min = self.config.min_margin,
                    "tag rejected: decision margin too low"
                );
                stats.rejected.push(TagRejection::LowMargin {
                    id,
                    margin,
                    min: self.config.min_margin,
                });
                continue;
            }
            let (ox, oy) = (f64::from(roi.x0), f64::from(roi.y0));
            let to_px = |p: [f64; 2]| {
                Vector2::new(
                    p[0] - LIBRARY_PIXEL_OFFSET_PX + ox,
                    p[1] - LIBRARY_PIXEL_OFFSET_PX + oy,
                )
            };
            let c = d.corners();
            out.push(Detection {
                id: Some(id),
                center: to_px(d.center()),
                corners: Some([to_px(c[0]), to_px(c[1]), to_px(c[2]), to_px(c[3])]),
                margin,
            });
        }
        stats.accepted = out.len();
        self.stats = stats;
        Ok(out)
    }
}

impl Search {
    /// [`FiducialTracker::find`] of [`AprilTagTracker`] in this camera.
    fn find(
        &mut self,
        image: &GrayImage,
        predicted_px: Option<Vector2<f64>>,
    ) -> Result<Option<Detection>, VisionError> {
        let crop =
            predicted_px.and_then(|p| Region::around(image, p, self.config.roi_half_size_px));
        let found = match crop
            .map(|roi| self.whole_in(image, roi))
            .transpose()?
            .flatten()
        {
            Some(d) => {
                self.stats.searched_roi = true;
                Some(d)
            }
            None => self.find_in_whole_image(image)?,
        };
        if let Some(d) = &found {
            self.last_side_px = longest_side_px(d);
        }
        Ok(found)
    }

    /// The followed tag found once in `roi` and whole in it ([`Region::holds_whole`]).
    fn whole_in(
        &mut self,
        image: &GrayImage,
        roi: Region,
    ) -> Result<Option<Detection>, VisionError> {
        let id = Some(self.config.follow_id);
        let mine: Vec<Detection> = self
            .detect_in(image, roi)?
            .into_iter()
            .filter(|d| d.id == id)
            .collect();
        self.stats.followed = mine.len();
        Ok(match <[Detection; 1]>::try_from(mine) {
            Ok([d]) if roi.holds_whole(&d, image) => Some(d),
            _ => None,
        })
    }

    /// The followed tag in the whole image: decimated first when the last tag was large
    /// enough ([`AprilTagConfig::locate_decimation`]), measured again at full resolution in a
    /// crop around what that found; else at full resolution. Two of it are ambiguous.
    fn find_in_whole_image(&mut self, image: &GrayImage) -> Result<Option<Detection>, VisionError> {
        let id = Some(self.config.follow_id);
        let decimate = self.config.locate_decimation > 1.0
            && self.config.decimation < self.config.locate_decimation
            && self.last_side_px >= LOCATE_MIN_SIDE_PX;
        if decimate {
            self.lib
                .detector
                .set_decimation(self.config.locate_decimation);
            let located = self.detect_all(image);
            self.lib.detector.set_decimation(self.config.decimation);
            let mine: Vec<Detection> = located?.into_iter().filter(|d| d.id == id).collect();
            match mine.len() {
                0 => {
                    self.stats.located_decimated = true;
                    return Ok(None);
                }
                1 => {
                    let half = self.config.roi_half_size_px.max(self.last_side_px as u32);
                    let at = Region::around(image, mine[0].center, half);
                    if let Some(d) = at
                        .map(|roi| self.whole_in(image, roi))
                        .transpose()?
                        .flatten()
                    {
                        self.stats.located_decimated = true;
                        return Ok(Some(d));
                    }
                }
                count => return Err(self.ambiguous(count)),
            }
        }
        let mut mine: Vec<Detection> = self
            .detect_all(image)?
            .into_iter()
            .filter(|d| d.id == id)
            .collect();
        self.stats.followed = mine.len();
        self.stats.located_decimated = false;
        match mine.len() {
            0 => Ok(None),
            1 => Ok(mine.pop()),
            count => Err(self.ambiguous(count)),
        }
    }

    fn ambiguous(&self, count: usize) -> VisionError {
        VisionError::Ambiguous {
            count,
            what: format!("{} id {}", self.config.family, self.config.follow_id),
        }
    }
}
