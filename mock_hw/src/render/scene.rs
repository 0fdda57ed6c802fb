//! The simulated scene: the end-effector fiducial plate, the target board with its cues, and a
//! textured background plane. All positions in the world (arm base) frame, metres.
//!
//! Surfaces return a reflectance in 0 (black) … 1 (white); exposure turns it into pixel values.

use nalgebra::{Vector2, Vector3};

use super::tag36h11::{TagPattern, BLACK_BORDER_WIDTH_CELLS, TOTAL_WIDTH_CELLS};

/// Reflectance of plates and boards (white paint).
pub const PLATE_REFLECTANCE: f64 = 0.85;
/// Reflectance of dark print (tag cells, discs, cues).
pub const INK_REFLECTANCE: f64 = 0.08;
/// Reflectance of the back of the fiducial plate.
pub const PLATE_BACK_REFLECTANCE: f64 = 0.3;

/// What is printed on the fiducial plate.
#[derive(Debug, Clone, PartialEq)]
pub enum FiducialPattern {
    /// An AprilTag; the plate's `size_m` is the width of its black square.
    Tag(TagPattern),
    /// A dark disc; the plate's `size_m` is its diameter.
    Disc,
}

/// A flat square plate carried by the end effector, with a pattern centred on `center`.
///
/// `s_axis` (unit) points along the pattern's columns (image right when seen from the front),
/// `t_axis` (unit, ⊥ `s_axis`) along its rows (image down). The printed face looks towards
/// `t_axis × s_axis`; seen from behind the plate is plain grey.
#[derive(Debug, Clone, PartialEq)]
pub struct Fiducial {
    /// Pattern centre (m, world): the point a detector reports.
    pub center: Vector3<f64>,
    /// Unit direction of the pattern columns (world).
    pub s_axis: Vector3<f64>,
    /// Unit direction of the pattern rows (world), ⊥ `s_axis`.
    pub t_axis: Vector3<f64>,
    /// Tag black-square width or disc diameter (m).
    pub size_m: f64,
    /// The pattern.
    pub pattern: FiducialPattern,
}

impl Fiducial {
    /// The corners of a tag's black square (m, world), in order around it: centre ∓ half the
    /// side along the columns (`s_axis`) and the rows (`t_axis`). For a disc, the corners of
    /// the square around it.
    pub fn corners(&self) -> [Vector3<f64>; 4] {
        let h = 0.5 * self.size_m;
        [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .map(|(a, b)| self.center + h * (a * self.s_axis + b * self.t_axis))
    }

    /// Half the side of the square plate (m): the tag's white border plus a margin, or twice the
    /// disc radius.
    pub fn plate_half_width_m(&self) -> f64 {
        match self.pattern {
            FiducialPattern::Tag(_) => {
                0.5 * self.size_m * (TOTAL_WIDTH_CELLS as f64 + 1.0)
                    / BLACK_BORDER_WIDTH_CELLS as f64
            }
            FiducialPattern::Disc => self.size_m,
        }
    }

    /// Unit normal of the printed face (towards a viewer that sees it unmirrored).
    pub fn face_normal(&self) -> Vector3<f64> {
        self.t_axis.cross(&self.s_axis)
    }

    /// The four plate corners (m, world), for bounding boxes.
    pub fn plate_corners(&self) -> [Vector3<f64>; 4] {
        let h = self.plate_half_width_m();
        let (s, t) = (self.s_axis * h, self.t_axis * h);
        [
            self.center - s - t,
            self.center + s - t,
            self.center + s + t,
            self.center - s + t,
        ]
    }

    /// The four outer corners of the tag's black square or the disc's bounding square (m,
    /// world), in the order top-left, top-right, bottom-right, bottom-left of the pattern.
    pub fn pattern_corners(&self) -> [Vector3<f64>; 4] {
        let h = 0.5 * self.size_m;
        let (s, t) = (self.s_axis * h, self.t_axis * h);
        [
            self.center - s - t,
            self.center + s - t,
            self.center + s + t,
            self.center - s + t,
        ]
    }

    fn hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<(f64, f64)> {
        let n = self.s_axis.cross(&self.t_axis);
        let t_ray = plane_hit(origin, dir, &self.center, &n)?;
        let p = origin + dir * t_ray;
        let d = p - self.center;
        let (s, t) = (d.dot(&self.s_axis), d.dot(&self.t_axis));
        let h = self.plate_half_width_m();
        if s.abs() > h || t.abs() > h {
            return None;
        }
        if dir.dot(&n) <= 0.0 {
            return Some((t_ray, PLATE_BACK_REFLECTANCE));
        }
        let r = match &self.pattern {
            FiducialPattern::Tag(tag) => {
                let cell = self.size_m / BLACK_BORDER_WIDTH_CELLS as f64;
                let half_cells = 0.5 * TOTAL_WIDTH_CELLS as f64;
                tag.reflectance_at(s / cell + half_cells, t / cell + half_cells)
                    .map(|w| INK_REFLECTANCE + w * (PLATE_REFLECTANCE - INK_REFLECTANCE))
                    .unwrap_or(PLATE_REFLECTANCE)
            }
            FiducialPattern::Disc => {
                if s * s + t * t <= 0.25 * self.size_m * self.size_m {
                    INK_REFLECTANCE
                } else {
                    PLATE_REFLECTANCE
                }
            }
        };
        Some((t_ray, r))
    }
}

/// A square target board with dark disc cues, both faces painted.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetBoard {
    /// Board centre (m, world).
    pub center: Vector3<f64>,
    /// First in-plane unit axis (world).
    pub e_t: Vector3<f64>,
    /// Second in-plane unit axis (world), ⊥ `e_t`.
    pub e_s: Vector3<f64>,
    /// Side of the square board (m).
    pub size_m: f64,
    /// Cue centres in board coordinates (m along `e_t`, `e_s`).
    pub cues: Vec<Vector2<f64>>,
    /// Cue radius (m).
    pub cue_radius_m: f64,
}

impl TargetBoard {
    /// Cue centres in the world (m).
    pub fn cue_positions(&self) -> Vec<Vector3<f64>> {
        self.cues
            .iter()
            .map(|c| self.center + self.e_t * c.x + self.e_s * c.y)
            .collect()
    }

    /// The four board corners (m, world).
    pub fn corners(&self) -> [Vector3<f64>; 4] {
        let h = 0.5 * self.size_m;
        let (a, b) = (self.e_t * h, self.e_s * h);
        [
            self.center - a - b,
            self.center + a - b,
            self.center + a + b,
            self.center - a + b,
        ]
    }

    fn hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<(f64, f64)> {
        let n = self.e_t.cross(&self.e_s);
        let t_ray = plane_hit(origin, dir, &self.center, &n)?;
        let d = origin + dir * t_ray - self.center;
        let (a, b) = (d.dot(&self.e_t), d.dot(&self.e_s));
        let h = 0.5 * self.size_m;
        if a.abs() > h || b.abs() > h {
            return None;
        }
        let r2 = self.cue_radius_m * self.cue_radius_m;
        let on_cue = self
            .cues
            .iter()
            .any(|c| (a - c.x).powi(2) + (b - c.y).powi(2) <= r2);
        Some((
            t_ray,
            if on_cue {
                INK_REFLECTANCE
            } else {
                PLATE_REFLECTANCE * 0.95
            },
        ))
    }
}

/// An infinite textured plane behind everything (a floor or a wall).
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    /// A point of the plane (m, world).
    pub point: Vector3<f64>,
    /// Unit normal (world); either side is textured.
    pub normal: Vector3<f64>,
}

impl Background {
    /// Smooth, tag-free texture: reflectance 0.2 … 0.6 from sinusoids of the in-plane
    /// coordinates (periods 3–13 cm).
    fn texture(&self, p: &Vector3<f64>) -> f64 {
        let helper = if self.normal.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let u_axis = self.normal.cross(&helper).normalize();
        let v_axis = self.normal.cross(&u_axis);
        let d = p - self.point;
        let (u, v) = (d.dot(&u_axis), d.dot(&v_axis));
        let tau = std::f64::consts::TAU;
        0.4 + 0.1 * (tau * u / 0.07).sin() * (tau * v / 0.05).sin()
            + 0.06 * (tau * (u + 0.6 * v) / 0.13).sin()
            + 0.04 * (tau * (0.8 * u - v) / 0.031).sin()
    }

    fn hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<(f64, f64)> {
        let t_ray = plane_hit(origin, dir, &self.point, &self.normal)?;
        Some((t_ray, self.texture(&(origin + dir * t_ray))))
    }
}

/// Everything a simulated camera can see.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The end-effector fiducial, if mounted.
    pub fiducial: Option<Fiducial>,
    /// The target board, if placed.
    pub board: Option<TargetBoard>,
    /// The background plane, if any.
    pub background: Option<Background>,
    /// Reflectance seen where a ray hits nothing.
    pub sky: f64,
}

impl Scene {
    /// Reflectance seen along the ray `origin + t·dir`, t > 0 (nearest surface).
    pub fn shade(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> f64 {
        self.shade_over(origin, dir, self.background_hit(origin, dir))
    }

    /// Where the ray meets the background and what it sees there: (ray parameter, reflectance).
    /// It depends on the background and the ray only, so a renderer whose camera does not move
    /// may keep it per ray ([`Self::shade_over`]).
    pub fn background_hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<(f64, f64)> {
        self.background.as_ref().and_then(|b| b.hit(origin, dir))
    }

    /// [`Self::shade`] with the ray's background hit already known (from
    /// [`Self::background_hit`] for this scene's background).
    pub fn shade_over(
        &self,
        origin: &Vector3<f64>,
        dir: &Vector3<f64>,
        background: Option<(f64, f64)>,
    ) -> f64 {
        let mut best: Option<(f64, f64)> = None;
        let hits = [
            self.fiducial.as_ref().and_then(|f| f.hit(origin, dir)),
            self.board.as_ref().and_then(|b| b.hit(origin, dir)),
            background,
        ];
        for h in hits.into_iter().flatten() {
            if !matches!(best, Some(b) if b.0 <= h.0) {
                best = Some(h);
            }
        }
        best.map(|b| b.1).unwrap_or(self.sky)
    }
}

/// Ray parameter t > 0 where `origin + t·dir` meets the plane through `point` with `normal`.
fn plane_hit(
    origin: &Vector3<f64>,
    dir: &Vector3<f64>,
    point: &Vector3<f64>,
    normal: &Vector3<f64>,
) -> Option<f64> {
    let den = dir.dot(normal);
    if den.abs() < 1e-12 {
        return None;
    }
    let t = (point - origin).dot(normal) / den;
    (t > 0.0 && t.is_finite()).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plate(pattern: FiducialPattern) -> Fiducial {
        // Facing the origin from z = 1: the viewer looks along +z, columns +x, rows +y.
        Fiducial {
            center: Vector3::new(0.0, 0.0, 1.0),
            s_axis: Vector3::x(),
            t_axis: Vector3::y(),
            size_m: 0.08,
            pattern,
        }
    }

    #[test]
    fn disc_and_plate_and_back() {
        let scene = Scene {
            fiducial: Some(plate(FiducialPattern::Disc)),
            board: None,
            background: None,
            sky: 0.5,
        };
        let o = Vector3::zeros();
        assert_eq!(scene.shade(&o, &Vector3::z()), INK_REFLECTANCE);
        let edge = Vector3::new(0.06, 0.0, 1.0).normalize();
        assert_eq!(scene.shade(&o, &edge), PLATE_REFLECTANCE);
        let miss = Vector3::new(0.2, 0.0, 1.0).normalize();
        assert_eq!(scene.shade(&o, &miss), 0.5);
        // From behind.
        let behind = Vector3::new(0.0, 0.0, 2.0);
        assert_eq!(scene.shade(&behind, &-Vector3::z()), PLATE_BACK_REFLECTANCE);
    }

    #[test]
    fn tag_cells_are_where_the_pattern_says() {
        let tag = TagPattern::tag36h11(3).unwrap();
        let f = plate(FiducialPattern::Tag(tag.clone()));
        let scene = Scene {
            fiducial: Some(f),
            board: None,
            background: None,
            sky: 0.5,
        };
        let cell = 0.08 / 8.0;
        for row in 0..10 {
            for col in 0..10 {
                let x = (col as f64 + 0.5 - 5.0) * cell;
                let y = (row as f64 + 0.5 - 5.0) * cell;
                let r = scene.shade(&Vector3::zeros(), &Vector3::new(x, y, 1.0).normalize());
                let want = if tag.cell(row, col).unwrap() {
                    PLATE_REFLECTANCE
                } else {
                    INK_REFLECTANCE
                };
                assert!((r - want).abs() < 1e-12, "cell {row},{col}");
            }
        }
    }

    #[test]
    fn nearest_surface_wins_and_cues_are_dark() {
        let board = TargetBoard {
            center: Vector3::new(0.0, 0.0, 2.0),
            e_t: Vector3::x(),
            e_s: Vector3::y(),
            size_m: 0.3,
            cues: vec![Vector2::new(0.05, 0.0), Vector2::new(-0.05, 0.05)],
            cue_radius_m: 0.01,
        };
        let cues = board.cue_positions();
        let scene = Scene {
            fiducial: Some(plate(FiducialPattern::Disc)),
            board: Some(board),
            background: Some(Background {
                point: Vector3::new(0.0, 0.0, 3.0),
                normal: Vector3::z(),
            }),
            sky: 1.0,
        };
        let o = Vector3::zeros();
        assert_eq!(scene.shade(&o, &Vector3::z()), INK_REFLECTANCE); // fiducial in front
        assert_eq!(scene.shade(&o, &cues[0].normalize()), INK_REFLECTANCE);
        let board_white = Vector3::new(0.1, -0.1, 2.0).normalize();
        let no_plate = Scene {
            fiducial: None,
            ..scene.clone()
        };
        assert!((no_plate.shade(&o, &board_white) - 0.85 * 0.95).abs() < 1e-12);
        assert_eq!(scene.shade(&o, &board_white), PLATE_REFLECTANCE); // the plate hides it
        let bg = scene.shade(&o, &Vector3::new(1.0, 0.0, 3.0).normalize());
        assert!((0.2..=0.6).contains(&bg), "{bg}");
    }
}
