//! The visibility policy of a preplan pose, written once for `hips calibrate` and the study:
//! whether the nominal kinematics put the fiducial where both nominal cameras see it whole,
//! facing them, with margins, and the tool inside the workspace box.
//!
//! Frames: world (arm base, m); pixels per `docs/conventions.md` (centre of the top-left pixel
//! at (0, 0), so the image spans −0.5 … size − 0.5).

use nalgebra::{Vector2, Vector3};

use crate::camera::CameraModel;
use crate::kinematics::Chain;

/// When a pose counts as seeing the fiducial.
#[derive(Debug, Clone, PartialEq)]
pub struct VisibilityPolicy {
    /// The fiducial's centre must project this far inside both image borders (px).
    pub image_margin_px: f64,
    /// The whole fiducial: the points this far from the centre (m) along each world axis
    /// must project inside both images as well (0 for a point).
    pub fiducial_radius_m: f64,
    /// For a flat fiducial: its printed face normal in the flange frame (unit) and the
    /// largest angle (rad) between it and the direction to each camera's centre.
    pub facing: Option<(Vector3<f64>, f64)>,
    /// Workspace box (min, max corners, world m) the tool point must be inside.
    pub workspace_m: Option<(Vector3<f64>, Vector3<f64>)>,
    /// The fiducial's outline (e.g. a plate's corners): points in the flange frame (m) that
    /// must each project inside both images with its margin; `None`: no outline.
    pub outline: Option<Outline>,
}

/// Points of a flat fiducial's outline that must all be seen.
#[derive(Debug, Clone, PartialEq)]
pub struct Outline {
    /// The points, in the flange frame (m).
    pub points_flange_m: Vec<Vector3<f64>>,
    /// How far inside both image borders each must project (px).
    pub margin_px: f64,
}

impl Outline {
    /// The corners of a square plate of side `side_m` (m) centred on `centre_flange_m`, in the
    /// flange plane spanned by the unit axes `s` and `t` (flange frame), `margin_px` inside
    /// the images.
    pub fn square(
        centre_flange_m: Vector3<f64>,
        s: Vector3<f64>,
        t: Vector3<f64>,
        side_m: f64,
        margin_px: f64,
    ) -> Self {
        let half = 0.5 * side_m;
        let points_flange_m = [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)]
            .iter()
            .map(|(a, b)| centre_flange_m + s * (a * half) + t * (b * half))
            .collect();
        Self {
            points_flange_m,
            margin_px,
        }
    }
}

impl Default for VisibilityPolicy {
    /// The centre 20 px inside both images; a point fiducial; no box.
    fn default() -> Self {
        Self {
            image_margin_px: 20.0,
            fiducial_radius_m: 0.0,
            facing: None,
            workspace_m: None,
            outline: None,
        }
    }
}

/// Whether pixel `q` is `margin_px` inside an image of `size` (width, height) px.
pub fn inside_image(q: &Vector2<f64>, size: (u32, u32), margin_px: f64) -> bool {
    q.x >= -0.5 + margin_px
        && q.y >= -0.5 + margin_px
        && q.x <= f64::from(size.0) - 0.5 - margin_px
        && q.y <= f64::from(size.1) - 0.5 - margin_px
}

/// The pixels `[left, right]` of world point `p` (m) in `cameras`, when it projects
/// `margin_px` inside both images; `None` otherwise (also when a projection fails).
pub fn in_both_images(
    cameras: &[CameraModel; 2],
    p: &Vector3<f64>,
    margin_px: f64,
) -> Option<[Vector2<f64>; 2]> {
    let l = cameras[0].project(p).ok()?;
    let r = cameras[1].project(p).ok()?;
    (inside_image(&l, size_of(&cameras[0]), margin_px)
        && inside_image(&r, size_of(&cameras[1]), margin_px))
    .then_some([l, r])
}

/// A model's image size (width, height) px, (0, 0) when it has none.
fn size_of(c: &CameraModel) -> (u32, u32) {
    c.image_size.map(|[w, h]| (w, h)).unwrap_or((0, 0))
}

impl VisibilityPolicy {
    /// The fiducial's pixels `[left, right]` at joints `q` by the chain and the models, when
    /// the pose passes every rule; `None` otherwise (also when FK or a projection fails).
    pub fn check(
        &self,
        chain: &Chain,
        cameras: &[CameraModel; 2],
        q: &[f64],
    ) -> Option<[Vector2<f64>; 2]> {
        let p = chain.fiducial_position(q).ok()?;
        if let Some((lo, hi)) = &self.workspace_m {
            let t = chain.tool_position(q).ok()?;
            if (0..3).any(|k| t[k] < lo[k] || t[k] > hi[k]) {
                return None;
            }
        }
        if let Some((normal, max_angle)) = &self.facing {
            let face = chain.world_from_flange(q).ok()?.rotation * normal;
            let min_cos = max_angle.cos();
            if cameras
                .iter()
                .any(|c| face.dot(&(c.c - p).normalize()) < min_cos)
            {
                return None;
            }
        }
        if let Some(outline) = &self.outline {
            let flange = chain.world_from_flange(q).ok()?;
            for point in &outline.points_flange_m {
                let e = flange.transform_point(&(*point).into()).coords;
                for c in cameras {
                    let px = c.project(&e).ok()?;
                    if !inside_image(&px, size_of(c), outline.margin_px) {
                        return None;
                    }
                }
            }
        }
        if self.fiducial_radius_m > 0.0 {
            for axis in 0..3 {
                for sign in [-1.0, 1.0] {
                    let mut e = p;
                    e[axis] += sign * self.fiducial_radius_m;
                    for c in cameras {
                        let px = c.project(&e).ok()?;
                        if !inside_image(&px, size_of(c), 0.0) {
                            return None;
                        }
                    }
                }
            }
        }
        in_both_images(cameras, &p, self.image_margin_px)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{left_truth, right_truth};

    #[test]
    fn each_rule_can_refuse_a_pose() {
        let chain = Chain::paper_arm();
        let cams = [left_truth(), right_truth()];
        // A pose in front of both cameras.
        let q = [0.0, 0.3, 0.9, 0.3];
        let p = chain.fiducial_position(&q).unwrap();
        let base = VisibilityPolicy::default();
        let px = base.check(&chain, &cams, &q).expect("visible");
        assert!((px[0] - cams[0].project(&p).unwrap()).norm() < 1e-12);
        // A huge margin, a fiducial too big for the images, a face turned away, a box that
        // ends before the tool: each refuses it.
        let refuse = [
            VisibilityPolicy {
                image_margin_px: 1e4,
                ..base.clone()
            },
            VisibilityPolicy {
                fiducial_radius_m: 5.0,
                ..base.clone()
            },
            VisibilityPolicy {
                facing: Some((Vector3::x(), 10f64.to_radians())),
                ..base.clone()
            },
            VisibilityPolicy {
                workspace_m: Some((Vector3::repeat(-1.0), Vector3::new(1.0, 1.0, p.z - 0.01))),
                ..base.clone()
            },
            VisibilityPolicy {
                outline: Some(Outline::square(
                    Vector3::zeros(),
                    Vector3::y(),
                    Vector3::z(),
                    3.0,
                    0.0,
                )),
                ..base.clone()
            },
        ];
        // A small plate's outline is seen where its centre is.
        let small = VisibilityPolicy {
            outline: Some(Outline::square(
                Vector3::zeros(),
                Vector3::y(),
                Vector3::z(),
                0.02,
                10.0,
            )),
            ..base.clone()
        };
        assert!(small.check(&chain, &cams, &q).is_some());
        for (i, v) in refuse.iter().enumerate() {
            assert!(v.check(&chain, &cams, &q).is_none(), "rule {i}");
        }
    }
}
