//! A tag's corners in the bundle fit: which detected corner is which of the chain's
//! [`Chain::fiducial_corners`].
//!
//! Why: a single fiducial point cannot tell a small rotation of the last link about an axis
//! from a translation of that link (both move the point alike), while the tool point, away
//! from the fiducial, moves differently under the two. The four corners of a tag show the
//! flange's orientation and separate them (e.g. the SO-101's wrist-roll zero from its gripper
//! link's offset).
//!
//! Matching: a detector reports corners in its own order (AprilTag: counter-clockwise in the
//! image from the tag's bottom-left), the chain lists them around the square in the flange
//! frame. Rather than tie the two conventions together, each observation's corners are
//! matched to the chain's projected through the start models: of the eight orderings around
//! the square (four starting corners, two directions) the one closest after both sets are
//! centred on their mean (the models' pose error shifts all four alike). A match whose RMS
//! misfit exceeds a third of the projected half-diagonal is not used (that camera's corners
//! are left out; its centre still counts).

use nalgebra::{Vector2, Vector3};

use crate::camera::CameraModel;
use crate::estimate::observation::Observation;
use crate::kinematics::Chain;

/// For each observation and camera, the detected corner matched to each of the chain's
/// corners (`order[c]` is the index into [`Observation::corners`] of chain corner `c`), or
/// `None` where the corners are not used.
pub(crate) type CornerMatch = Vec<[Option<[usize; 4]>; 2]>;

/// The eight orderings of four corners around a square.
fn orderings() -> [[usize; 4]; 8] {
    let mut out = [[0; 4]; 8];
    for k in 0..4 {
        out[k] = [k, (k + 1) % 4, (k + 2) % 4, (k + 3) % 4];
        out[4 + k] = [k, (k + 3) % 4, (k + 2) % 4, (k + 1) % 4];
    }
    out
}

fn centred(p: &[Vector2<f64>; 4]) -> [Vector2<f64>; 4] {
    let mean = p.iter().sum::<Vector2<f64>>() / 4.0;
    p.map(|q| q - mean)
}

/// The ordering of `detected` that best matches `predicted` (both px), if it fits within a
/// third of the predicted half-diagonal (RMS).
fn best_ordering(
    predicted: &[Vector2<f64>; 4],
    detected: &[Vector2<f64>; 4],
) -> Option<[usize; 4]> {
    let p = centred(predicted);
    let d = centred(detected);
    let half_diagonal = p.iter().map(|q| q.norm()).sum::<f64>() / 4.0;
    let (order, ssd) = orderings()
        .into_iter()
        .map(|o| {
            let ssd: f64 = (0..4).map(|c| (p[c] - d[o[c]]).norm_squared()).sum();
            (o, ssd)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let rms = (ssd / 4.0).sqrt();
    (rms.is_finite() && half_diagonal > 0.0 && rms <= half_diagonal / 3.0).then_some(order)
}

/// Match every observation's corners to `chain`'s through `models` (see the module notes).
/// Without corners in the chain, or `enabled` false, nothing is matched.
pub(crate) fn match_corners(
    chain: &Chain,
    models: &[CameraModel; 2],
    observations: &[Observation],
    enabled: bool,
) -> CornerMatch {
    let none = vec![[None, None]; observations.len()];
    let Some(flange) = chain.fiducial_corners().filter(|_| enabled) else {
        return none;
    };
    observations
        .iter()
        .map(|o| {
            let Ok(pose) = chain.pose(&o.joints) else {
                return [None, None];
            };
            let world: [Vector3<f64>; 4] = flange.map(|c| pose.point(&c));
            let mut out = [None, None];
            for (cam, slot) in out.iter_mut().enumerate() {
                let (Some(detected), Some(_)) = (&o.corners[cam], o.pixels[cam]) else {
                    continue;
                };
                let projected: Option<Vec<Vector2<f64>>> =
                    world.iter().map(|p| models[cam].project(p).ok()).collect();
                let Some(projected) = projected else { continue };
                let predicted = [projected[0], projected[1], projected[2], projected[3]];
                *slot = best_ordering(&predicted, detected);
            }
            out
        })
        .collect()
}

/// Residual rows the matched corners add (two per corner).
pub(crate) fn corner_rows(matched: &CornerMatch) -> usize {
    8 * matched.iter().flatten().filter(|m| m.is_some()).count()
}

/// How a bundle fit used a tag's corners: what a user checks when the tag's size or directions
/// in the rig file may be wrong.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CornerFit {
    /// Views (one camera at one observation) whose four corners were fitted.
    pub views_fitted: usize,
    /// Views whose detected corners matched none of the orderings of the chain's projected
    /// corners (left to their centre).
    pub views_unmatched: usize,
    /// RMS residual of the fitted corners (px), `None` with none fitted.
    pub rms_px: Option<f64>,
}

impl CornerFit {
    /// The counts of `matched` for `observations` (with the chain's corners known), and the
    /// RMS of the corner residuals `residuals` (px, two per corner).
    pub(crate) fn of(
        matched: &CornerMatch,
        observations: &[Observation],
        chain_has_corners: bool,
        residuals: &[f64],
    ) -> Self {
        let views_fitted = matched.iter().flatten().filter(|m| m.is_some()).count();
        let detected = observations
            .iter()
            .flat_map(|o| (0..2).filter(move |&k| o.corners[k].is_some() && o.pixels[k].is_some()))
            .count();
        let views_unmatched = if chain_has_corners {
            detected - views_fitted.min(detected)
        } else {
            0
        };
        let rms_px = (!residuals.is_empty()).then(|| {
            (residuals.iter().map(|r| r * r).sum::<f64>() / (residuals.len() / 2) as f64).sqrt()
        });
        Self {
            views_fitted,
            views_unmatched,
            rms_px,
        }
    }

    /// A warning when the corners fit much worse than the centres (`centre_rms_px`, px) or
    /// many views went unmatched: the signs of a tag whose size or directions in the rig file
    /// are not the printed tag's.
    pub fn warning(&self, centre_rms_px: f64) -> Option<String> {
        let views = self.views_fitted + self.views_unmatched;
        let worse = self.rms_px.filter(|&r| r > (3.0 * centre_rms_px).max(1.0));
        let unmatched = views > 0 && 4 * self.views_unmatched > views;
        (worse.is_some() || unmatched).then(|| {
            format!(
                "the tag's corners fit {} px RMS against {centre_rms_px:.2} px for its centre and \
                 {} of {views} views matched no ordering of the corners: check [fiducial] \
                 size_mm (the black square), offset_mm, normal and up against the printed tag, \
                 or set [hips] tag_corners = false",
                self.rms_px.map_or("no".to_string(), |r| format!("{r:.2}")),
                self.views_unmatched
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(centre: Vector2<f64>, half: f64, angle: f64) -> [Vector2<f64>; 4] {
        [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(a, b)| {
            let (s, c) = angle.sin_cos();
            centre + half * Vector2::new(c * a - s * b, s * a + c * b)
        })
    }

    #[test]
    fn a_corner_fit_much_worse_than_the_centres_is_named() {
        let good = CornerFit {
            views_fitted: 80,
            views_unmatched: 0,
            rms_px: Some(0.4),
        };
        assert_eq!(good.warning(0.3), None);
        let worse = CornerFit {
            rms_px: Some(2.5),
            ..good
        };
        let w = worse.warning(0.3).unwrap();
        assert!(w.contains("2.50 px") && w.contains("size_mm"), "{w}");
        let unmatched = CornerFit {
            views_fitted: 10,
            views_unmatched: 70,
            rms_px: Some(0.4),
        };
        assert!(unmatched.warning(0.3).unwrap().contains("70 of 80 views"));
    }

    #[test]
    fn every_ordering_of_a_square_is_found_and_a_wrong_shape_is_not_matched() {
        let predicted = square(Vector2::new(100.0, 80.0), 20.0, 0.1);
        // Detected 12 px away (a pose error), turned 5°, in each of the eight orders.
        let seen = square(Vector2::new(112.0, 75.0), 20.0, 0.1 + 5f64.to_radians());
        for o in orderings() {
            let mut detected = [Vector2::zeros(); 4];
            for c in 0..4 {
                detected[o[c]] = seen[c];
            }
            assert_eq!(best_ordering(&predicted, &detected), Some(o));
        }
        // A quad turned by 45° matches no ordering within a third of the half-diagonal.
        let turned = square(Vector2::new(100.0, 80.0), 20.0, 0.1 + 45f64.to_radians());
        assert_eq!(best_ordering(&predicted, &turned), None);
        let nan = [Vector2::new(f64::NAN, 0.0); 4];
        assert_eq!(best_ordering(&predicted, &nan), None);
    }
}
