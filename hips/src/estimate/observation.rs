//! [`Observation`]: one stop of the arm as the estimators see it — the joints read back, the
//! fiducial pixel in each camera and, for a tag, its four corners. Written here, below both the estimators and the HIPS loop
//! (which re-exports it), so neither depends on the other.

use nalgebra::Vector2;

use crate::error::{HipsError, Result};

/// One stop of the arm: the joints read back at rest and the fiducial pixel in each camera,
/// `None` where it was not seen.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Joint angles read at rest after the move (rad).
    pub joints: Vec<f64>,
    /// Fiducial pixel per camera `[left, right]` (px), `None` when not seen.
    pub pixels: [Option<Vector2<f64>>; 2],
    /// Why a camera gave no pixel (tracker error text), per camera.
    pub misses: [Option<String>; 2],
    /// A tag's four corner pixels per camera (px), in the detector's order; `None` for a
    /// fiducial without corners (a blob, the oracle) or where it was not seen. The bundle fit
    /// uses them with [`crate::kinematics::Chain::fiducial_corners`] to see the flange's
    /// orientation, which a single point cannot show.
    pub corners: [Option<[Vector2<f64>; 4]>; 2],
}

impl Observation {
    /// An observation seen in both cameras (no misses).
    pub fn stereo(joints: Vec<f64>, left_px: Vector2<f64>, right_px: Vector2<f64>) -> Self {
        Self {
            joints,
            pixels: [Some(left_px), Some(right_px)],
            misses: [None, None],
            corners: [None, None],
        }
    }

    /// The same observation with the tag's corner pixels `[left, right]` (px).
    pub fn with_corners(mut self, corners: [Option<[Vector2<f64>; 4]>; 2]) -> Self {
        self.corners = corners;
        self
    }

    /// Refuse non-finite joints or pixels; `index` names the observation in the error.
    pub fn validate(&self, index: usize) -> Result<()> {
        if let Some((j, x)) = self.joints.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(HipsError::NotFinite {
                what: format!("observation {index} joint {j}"),
                value: *x,
            });
        }
        for (k, q) in self.pixels.iter().enumerate() {
            if let Some(q) = q {
                if let Some((c, x)) = q.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                    return Err(HipsError::NotFinite {
                        what: format!("observation {index} camera {k} pixel[{c}]"),
                        value: *x,
                    });
                }
            }
        }
        for (k, corners) in self.corners.iter().enumerate() {
            let Some(corners) = corners else { continue };
            for (c, q) in corners.iter().enumerate() {
                if let Some(x) = q.iter().find(|x| !x.is_finite()) {
                    return Err(HipsError::NotFinite {
                        what: format!("observation {index} camera {k} corner {c}"),
                        value: *x,
                    });
                }
            }
        }
        Ok(())
    }
}
