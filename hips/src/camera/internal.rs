//! JPL internal ("derived") parameters of the linear core (spec §2.3).

use serde::{Deserialize, Serialize};

use super::CameraModel;

/// JPL internal parameters of the CAHV core of a model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Internal {
    /// Horizontal focal length `|A × H|` (px).
    pub hs: f64,
    /// Horizontal principal-point coordinate `A·H` (px).
    pub hc: f64,
    /// Vertical focal length `|A × V|` (px).
    pub vs: f64,
    /// Vertical principal-point coordinate `A·V` (px).
    pub vc: f64,
    /// Angle between the image axes H′ and V′ (rad): −π/2 for a normal, unskewed camera.
    pub theta: f64,
}

impl CameraModel {
    /// The JPL internal parameters (hs, hc, vs, vc, θ) of the model's linear core.
    pub fn internal(&self) -> Internal {
        let a = &self.a;
        let axh = a.cross(&self.h);
        let axv = a.cross(&self.v);
        Internal {
            hs: axh.norm(),
            hc: a.dot(&self.h),
            vs: axv.norm(),
            vc: a.dot(&self.v),
            theta: self.v.cross(&self.h).dot(a).atan2(axv.dot(&axh)),
        }
    }
}
