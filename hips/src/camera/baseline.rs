//! Which way a stereo pair's baseline points: a check on two fitted models that catches a
//! left/right swap (cameras plugged the other way round, or a rig naming them wrongly).
//!
//! In the left camera's frame the right camera's centre lies to the right, i.e. along the
//! left camera's image x axis `H' = H − (H·A) A` (the direction of increasing column). A pair
//! whose right centre lies along −H' has been swapped.

use serde::Serialize;

use super::CameraModel;

/// The right camera's centre seen from the left camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BaselineCheck {
    /// |C_right − C_left| (model units, m inside hips).
    pub baseline_m: f64,
    /// The component of C_right − C_left along the left camera's image x axis (m); positive
    /// for a correctly named pair.
    pub along_image_x_m: f64,
}

impl BaselineCheck {
    /// Whether the right camera is on the left camera's left: the pair is swapped.
    pub fn swapped(&self) -> bool {
        self.along_image_x_m < 0.0
    }

    /// A warning for the calibration report, `None` when the baseline points the right way.
    pub fn warning(&self) -> Option<String> {
        self.swapped().then(|| {
            format!(
                "the fitted baseline points the wrong way: the right camera's centre is {:.1} mm \
                 to the LEFT of the left camera (baseline {:.1} mm); left and right are probably \
                 swapped (check the rig's left_device/right_device and left_identity)",
                -self.along_image_x_m * 1e3,
                self.baseline_m * 1e3
            )
        })
    }
}

/// Check the direction of the baseline of a (left, right) pair of models.
pub fn check_baseline(left: &CameraModel, right: &CameraModel) -> BaselineCheck {
    let d = right.c - left.c;
    let x = left.h - left.a * left.h.dot(&left.a);
    let n = x.norm();
    BaselineCheck {
        baseline_m: d.norm(),
        along_image_x_m: if n > 0.0 { d.dot(&x) / n } else { 0.0 },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{left_truth, right_truth};

    #[test]
    fn a_swapped_pair_is_reported() {
        let (l, r) = (left_truth(), right_truth());
        let ok = check_baseline(&l, &r);
        assert!(!ok.swapped() && ok.warning().is_none(), "{ok:?}");
        assert!(ok.along_image_x_m > 0.5 * ok.baseline_m, "{ok:?}");
        let bad = check_baseline(&r, &l);
        assert!(bad.swapped(), "{bad:?}");
        assert!((bad.baseline_m - ok.baseline_m).abs() < 1e-12);
        let w = bad.warning().unwrap();
        assert!(w.contains("wrong way") && w.contains("swapped"), "{w}");
    }
}
