//! The oracle as hardware ([`StereoCamera`] + [`FiducialTracker`]): each capture projects
//! where the fiducial truly is with the truth cameras, adds the oracle's Gaussian noise
//! ([`OracleStereo`]), and hands the two pixels to the paired [`OracleTracker`]; the frames are
//! 1 × 1 placeholders. The paper's measurement model (`paper-study.md`), run by the same HIPS
//! loop as rendered images and a real detector.
//!
//! With the truth tag's four corners ([`OracleCameras::with_corners`]), each corner is seen
//! with its own noise from a second stream, so the centres' draws stay the ones they are
//! without corners.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use hips::camera::CameraModel;
use hips::hardware::{Detection, FiducialTracker, Frame, StereoCamera, StereoFrame};
use image::GrayImage;
use nalgebra::{Vector2, Vector3};

use crate::clock::SimClock;
use crate::error::MockError;
use crate::oracle::OracleStereo;

/// Where the fiducial truly is now (m, world): asked at every capture.
pub type FiducialTruth = Box<dyn FnMut() -> Result<Vector3<f64>, MockError> + Send>;

/// Where the truth tag's four corners are now (m, world), `None` when there is no tag.
pub type CornersTruth = Box<dyn FnMut() -> Result<Option<[Vector3<f64>; 4]>, MockError> + Send>;

/// What the oracle saw of the fiducial in one image: its centre and, for a tag, its corners.
pub type OracleSeen = (Vector2<f64>, Option<[Vector2<f64>; 4]>);

/// Measurements captured and not yet handed to the tracker (left, then right).
type Queue = Arc<Mutex<VecDeque<Option<OracleSeen>>>>;

fn lock(q: &Queue) -> MutexGuard<'_, VecDeque<Option<OracleSeen>>> {
    match q.lock() {
        Ok(g) => g,
        Err(poisoned) => poisoned.into_inner(),
    }
}

/// The stream the corners' noise restarts from when the centres' restarts from `stream`.
fn corner_stream(stream: u64) -> u64 {
    stream ^ 0xc0e7
}

/// Oracle "cameras": see the module documentation.
pub struct OracleCameras {
    oracle: OracleStereo<CameraModel>,
    fiducial: FiducialTruth,
    corners: Option<(CornersTruth, OracleStereo<CameraModel>)>,
    queue: Queue,
    clock: SimClock,
    sequence: u64,
}

/// Simulated time between two captures.
const FRAME_INTERVAL: Duration = Duration::from_millis(33);

/// The tracker paired with [`OracleCameras`]: each `find` hands out the next image's
/// measurement (left, then right, as the HIPS loop asks for them).
pub struct OracleTracker {
    queue: Queue,
}

impl OracleCameras {
    /// Oracle cameras measuring with `oracle` (the truth models, σ, seed) where `fiducial`
    /// says the fiducial is, advancing `clock` by 33 ms a capture; and their tracker.
    pub fn new(
        oracle: OracleStereo<CameraModel>,
        fiducial: FiducialTruth,
        clock: SimClock,
    ) -> (Self, OracleTracker) {
        let queue: Queue = Arc::new(Mutex::new(VecDeque::new()));
        (
            Self {
                oracle,
                fiducial,
                corners: None,
                queue: queue.clone(),
                clock,
                sequence: 0,
            },
            OracleTracker { queue },
        )
    }

    /// Also measure the tag's corners where `corners` says they are, with the noise of
    /// `noise` (its own stream).
    pub fn with_corners(mut self, corners: CornersTruth, noise: OracleStereo<CameraModel>) -> Self {
        self.corners = Some((corners, noise));
        self
    }

    /// Restart the noise draws from `stream` (the centres'; the corners' from a stream derived
    /// from it): the study restarts them for every method on a target, so that the methods
    /// meet the same noise.
    pub fn reseed(&mut self, stream: u64) {
        self.oracle.reseed(stream);
        if let Some((_, noise)) = self.corners.as_mut() {
            noise.reseed(corner_stream(stream));
        }
    }

    /// The tag's corners seen in both images (noisy), or `None` (no tag, or a corner outside
    /// an image).
    fn corners_seen(&mut self) -> Result<Option<[[Vector2<f64>; 4]; 2]>, MockError> {
        let Some((truth, noise)) = self.corners.as_mut() else {
            return Ok(None);
        };
        let Some(points) = truth()? else {
            return Ok(None);
        };
        let mut out = [[Vector2::zeros(); 4]; 2];
        for (c, p) in points.iter().enumerate() {
            let Some(seen) = noise.observe(p) else {
                return Ok(None);
            };
            out[0][c] = seen[0];
            out[1][c] = seen[1];
        }
        Ok(Some(out))
    }
}

impl StereoCamera for OracleCameras {
    type Error = MockError;

    fn capture(&mut self) -> Result<StereoFrame, MockError> {
        let p = (self.fiducial)()?;
        let seen = self.oracle.observe(&p);
        let corners = self.corners_seen()?;
        {
            let mut q = lock(&self.queue);
            q.clear();
            for k in 0..2 {
                q.push_back(seen.map(|s| (s[k], corners.map(|c| c[k]))));
            }
        }
        self.clock.advance(FRAME_INTERVAL);
        self.sequence += 1;
        let frame = |sequence| Frame {
            image: GrayImage::new(1, 1),
            timestamp: self.clock.now(),
            sequence,
        };
        Ok(StereoFrame {
            left: frame(self.sequence),
            right: frame(self.sequence),
        })
    }
}

impl FiducialTracker for OracleTracker {
    type Error = MockError;

    fn find(
        &mut self,
        _image: &GrayImage,
        _predicted_px: Option<Vector2<f64>>,
    ) -> Result<Option<Detection>, MockError> {
        let seen = lock(&self.queue)
            .pop_front()
            .ok_or(MockError::OracleEmpty)?;
        Ok(seen.map(|(center, corners)| Detection {
            id: None,
            center,
            corners,
            margin: f64::INFINITY,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper_cameras::paper_camera_pair;

    fn pair() -> [CameraModel; 2] {
        paper_camera_pair().unwrap()
    }

    /// A capture hands the tracker the oracle's own draws (left, then right); a point out of
    /// view is a miss in both; asking for more than was captured is an error; reseeding gives
    /// the same draws again.
    #[test]
    fn the_tracker_finds_what_the_oracle_measured() {
        let truth = Arc::new(Mutex::new(Vector3::new(0.5, 0.0, 0.15)));
        let t = truth.clone();
        let fiducial: FiducialTruth = Box::new(move || Ok(*t.lock().unwrap()));
        let oracle = OracleStereo::new(pair(), 0.5, 3).unwrap();
        let mut expected = OracleStereo::new(pair(), 0.5, 3).unwrap();
        let (mut cams, mut tracker) = OracleCameras::new(oracle, fiducial, SimClock::new());
        let image = GrayImage::new(1, 1);
        let want = expected.observe(&truth.lock().unwrap().clone()).unwrap();
        cams.capture().unwrap();
        for w in want {
            let d = tracker.find(&image, None).unwrap().unwrap();
            assert_eq!(d.center, w);
            assert_eq!(d.corners, None);
        }
        assert!(matches!(
            tracker.find(&image, None),
            Err(MockError::OracleEmpty)
        ));
        *truth.lock().unwrap() = Vector3::new(0.5, 40.0, 0.15);
        cams.capture().unwrap();
        assert_eq!(tracker.find(&image, None).unwrap(), None);
        assert_eq!(tracker.find(&image, None).unwrap(), None);
        *truth.lock().unwrap() = Vector3::new(0.5, 0.0, 0.15);
        cams.reseed(3);
        cams.capture().unwrap();
        assert_eq!(tracker.find(&image, None).unwrap().unwrap().center, want[0]);
    }
}
