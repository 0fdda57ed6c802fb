//! HIPS targets: an image-plane target (one pixel in each camera) or a target frame from
//! three or more cues with offsets (paper §3), resolved to a 3-D point in the world frame (m)
//! with the current camera models, and mapped back into both image planes.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::triangulate::{triangulate, TriangulationMethod};
use crate::camera::CameraModel;
use crate::error::{HipsError, Result};
use crate::target_frame::TargetFrame;

/// A pixel in each camera of the stereo pair (px): `[left, right]`.
pub type StereoPixel = [Vector2<f64>; 2];

/// What the tool is to be put on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Target {
    /// A point seen at these pixels (a cue, a correlated feature, a hand-picked point).
    Image(StereoPixel),
    /// A target frame from ≥ 3 non-collinear cues (cue 0 the origin, cue 1 the ê_t direction)
    /// and the target's offsets (a_x, a_y, a_z) along (ê_t, ê_s, ê_n) (m), eq. 6.
    Frame {
        /// The cues' pixels in both cameras.
        cues: Vec<StereoPixel>,
        /// Offsets of the target from cue 0 (m).
        offsets_m: Vector3<f64>,
    },
}

/// A target resolved with a pair of camera models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetEstimate {
    /// The 3-D target (world frame, m), in the frame of the arm's nominal kinematics.
    pub point: Vector3<f64>,
    /// The target frame, for frame targets.
    pub frame: Option<TargetFrame>,
    /// The target mapped back into both image planes with the same models (px).
    pub image_px: StereoPixel,
}

fn check_pixel(what: &str, q: &Vector2<f64>) -> Result<()> {
    for (i, x) in q.iter().enumerate() {
        if !x.is_finite() {
            return Err(HipsError::NotFinite {
                what: format!("{what}[{i}]"),
                value: *x,
            });
        }
    }
    Ok(())
}

/// Triangulate one stereo pixel pair with the models (optimal, maximum likelihood), world m.
pub fn triangulate_pixel(models: [&CameraModel; 2], q: &StereoPixel) -> Result<Vector3<f64>> {
    check_pixel("left target pixel", &q[0])?;
    check_pixel("right target pixel", &q[1])?;
    let t = triangulate(
        models[0],
        models[1],
        &q[0],
        &q[1],
        0.0,
        TriangulationMethod::Optimal,
    )?;
    Ok(t.point)
}

/// Project a 3-D point (world, m) into both image planes (px).
pub fn image_targets(models: [&CameraModel; 2], point: &Vector3<f64>) -> Result<StereoPixel> {
    Ok([models[0].project(point)?, models[1].project(point)?])
}

impl Target {
    /// Resolve the target with the current models: triangulate the pixel (or every cue, fit
    /// the frame, apply the offsets), then map the 3-D target back into both images.
    pub fn resolve(&self, models: [&CameraModel; 2]) -> Result<TargetEstimate> {
        let (point, frame) = match self {
            Target::Image(q) => (triangulate_pixel(models, q)?, None),
            Target::Frame { cues, offsets_m } => {
                if let Some((i, x)) = offsets_m.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                    return Err(HipsError::NotFinite {
                        what: format!("target offset[{i}] (m)"),
                        value: *x,
                    });
                }
                let pts = cues
                    .iter()
                    .enumerate()
                    .map(|(i, q)| {
                        triangulate_pixel(models, q).map_err(|e| HipsError::DegenerateData {
                            reason: format!("cue {i} does not triangulate: {e}"),
                        })
                    })
                    .collect::<Result<Vec<_>>>()?;
                let f = TargetFrame::from_cues(&pts)?;
                (f.target_point(offsets_m), Some(f))
            }
        };
        let image_px = image_targets(models, &point)?;
        Ok(TargetEstimate {
            point,
            frame,
            image_px,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{left_truth, right_truth};

    fn px(p: &Vector3<f64>) -> StereoPixel {
        [
            left_truth().project(p).unwrap(),
            right_truth().project(p).unwrap(),
        ]
    }

    #[test]
    fn image_target_round_trip() {
        let (l, r) = (left_truth(), right_truth());
        let p = Vector3::new(0.55, 0.05, 0.2);
        let e = Target::Image(px(&p)).resolve([&l, &r]).unwrap();
        assert!((e.point - p).norm() < 1e-9);
        assert!((e.image_px[0] - px(&p)[0]).norm() < 1e-6);
        let bad = Target::Image([Vector2::new(f64::NAN, 0.0), Vector2::zeros()]);
        assert!(bad.resolve([&l, &r]).is_err());
    }

    #[test]
    fn frame_target_from_three_cues() {
        let (l, r) = (left_truth(), right_truth());
        // A horizontal board at z = 0.25 m (z down: the normal points down, away from the base).
        let cues = [
            Vector3::new(0.50, -0.05, 0.25),
            Vector3::new(0.60, -0.05, 0.25),
            Vector3::new(0.50, 0.08, 0.25),
        ];
        let t = Target::Frame {
            cues: cues.iter().map(px).collect(),
            offsets_m: Vector3::new(0.03, 0.02, -0.01),
        };
        let e = t.resolve([&l, &r]).unwrap();
        let f = e.frame.clone().unwrap();
        assert!((f.e_n - Vector3::z()).norm() < 1e-8);
        assert!((f.e_t - Vector3::x()).norm() < 1e-8);
        // ê_s = ê_n × ê_t = z × x = y.
        let expect = cues[0] + Vector3::new(0.03, 0.02, -0.01);
        assert!((e.point - expect).norm() < 1e-8, "{:?}", e.point);
        assert!((e.image_px[1] - px(&expect)[1]).norm() < 1e-5);
        let collinear = Target::Frame {
            cues: [0.0, 0.05, 0.1]
                .iter()
                .map(|d| px(&Vector3::new(0.5 + d, 0.0, 0.25)))
                .collect(),
            offsets_m: Vector3::zeros(),
        };
        let err = collinear.resolve([&l, &r]).unwrap_err().to_string();
        assert!(err.contains("collinear"), "{err}");
    }
}
