//! The fiducial tracker of a rig behind one [`FiducialTracker`]: AprilTag, blob, the oracle's
//! queue of truth projections, each optionally recorded; and the tracker a rig file's
//! `[fiducial]` asks for.

use anyhow::{bail, Context, Result};
use hips::hardware::{Detection, FiducialTracker};
use hips_bin::record::Recorder;
use image::GrayImage;
use nalgebra::Vector2;
use vision::apriltag::{AprilTagConfig, AprilTagTracker, TagFamily};
use vision::blob::{BlobConfig, BlobPolarity, BlobTracker};

use super::hardware::HardwareError;
use crate::rig::{FiducialKind, Rig};
use mock_hw::OracleTracker;

/// The fiducial tracker of a rig.
pub enum RigTracker {
    /// An AprilTag (`fiducial.kind = "apriltag"`).
    AprilTag(Box<AprilTagTracker>),
    /// A round blob (`fiducial.kind = "blob"`).
    Blob(Box<BlobTracker>),
    /// The oracle's measurements, in capture order (left, then right).
    Oracle(OracleTracker),
    /// Any of the above, each answer also going to the recording (`--record`).
    Recorded(Box<RigTracker>, Recorder),
}

impl FiducialTracker for RigTracker {
    type Error = HardwareError;

    fn find(
        &mut self,
        image: &GrayImage,
        predicted_px: Option<Vector2<f64>>,
    ) -> Result<Option<Detection>, HardwareError> {
        Ok(match self {
            RigTracker::AprilTag(t) => t.find(image, predicted_px)?,
            RigTracker::Blob(t) => t.find(image, predicted_px)?,
            RigTracker::Oracle(t) => t.find(image, predicted_px)?,
            RigTracker::Recorded(t, r) => {
                let found = t.find(image, predicted_px)?;
                r.detection(found.as_ref());
                found
            }
        })
    }

    /// Each tracker's own `find_pair` (the AprilTag tracker searches both images at once); a
    /// recorded one records the left answer, then the right, as `find` in turn would.
    fn find_pair(
        &mut self,
        images: [&GrayImage; 2],
        predicted_px: [Option<Vector2<f64>>; 2],
    ) -> [Result<Option<Detection>, HardwareError>; 2] {
        match self {
            RigTracker::AprilTag(t) => erased(t.find_pair(images, predicted_px)),
            RigTracker::Blob(t) => erased(t.find_pair(images, predicted_px)),
            RigTracker::Oracle(t) => erased(t.find_pair(images, predicted_px)),
            RigTracker::Recorded(t, r) => {
                let found = t.find_pair(images, predicted_px);
                for d in found.iter().flatten() {
                    r.detection(d.as_ref());
                }
                found
            }
        }
    }
}

/// Both answers of an inner tracker's `find_pair` with its error as the rig's.
fn erased<E: Into<HardwareError>>(
    found: [Result<Option<Detection>, E>; 2],
) -> [Result<Option<Detection>, HardwareError>; 2] {
    found.map(|f| f.map_err(Into::into))
}

/// The tracker a rig's `[fiducial]` asks for (the oracle's is made with the mock cameras).
pub(super) fn tracker_of(rig: &Rig) -> Result<RigTracker> {
    let f = &rig.fiducial;
    Ok(match f.kind {
        FiducialKind::Apriltag => {
            let family: TagFamily = f.family.parse().context("fiducial.family")?;
            let t = AprilTagTracker::new(AprilTagConfig {
                family,
                follow_id: f.id,
                min_margin: f.min_margin,
                roi_half_size_px: f.search_half_size_px,
                locate_decimation: f.locate_decimation,
                ..AprilTagConfig::default()
            })
            .context("fiducial: AprilTag tracker")?;
            RigTracker::AprilTag(Box::new(t))
        }
        FiducialKind::Blob => {
            let polarity = match f.blob_polarity.as_str() {
                "dark" => BlobPolarity::Dark,
                "bright" => BlobPolarity::Bright,
                other => bail!("fiducial.blob_polarity '{other}': expected dark or bright"),
            };
            let t = BlobTracker::new(BlobConfig {
                polarity,
                ..BlobConfig::default()
            })
            .context("fiducial: blob tracker")?;
            RigTracker::Blob(Box::new(t))
        }
    })
}
