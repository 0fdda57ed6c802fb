//! Ray-casting rasteriser: every pixel is supersampled, each sub-pixel is unprojected through
//! the camera model and the ray is shaded by the [`Scene`]. Distortion is therefore exact.
//!
//! Speed: pixels inside regions of interest (the projected fiducial plate and target board,
//! with a margin) are supersampled; elsewhere either one ray per pixel or a flat value is used.
//! Outside the regions of interest only the background and the sky can be seen, and the camera
//! does not move, so those single-ray values are traced once and kept until the background
//! changes. For the same reason a sub-pixel's ray never changes, nor what it sees of the
//! background: each is unprojected through the model, and met with the background, the first
//! time a region of interest covers it, and kept (the CAHVOR unprojection, an iteration, was a
//! quarter of a rendered study's time, the background's texture a third after that); the
//! images are the same to the bit.

use nalgebra::{Vector2, Vector3};

use super::scene::{Background, Scene};

/// The geometry a renderer needs from a camera model (world frame, metres; pixels per
/// `docs/conventions.md`).
pub trait RayModel {
    /// Image size (columns, rows).
    fn image_size(&self) -> (u32, u32);
    /// Ray (origin, unit direction) of pixel `q`, or `None` where the model has none.
    fn ray(&self, q: &Vector2<f64>) -> Option<(Vector3<f64>, Vector3<f64>)>;
    /// Pixel of world point `p`, or `None` when it does not project.
    fn pixel(&self, p: &Vector3<f64>) -> Option<Vector2<f64>>;
}

/// What is drawn outside the regions of interest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outside {
    /// One ray per pixel through its centre, shaded with the background and the sky only
    /// (traced once per camera and background, then reused).
    SingleSample,
    /// A constant reflectance, nothing is traced.
    Flat(f64),
}

/// Rendering options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderSettings {
    /// Sub-pixels per pixel side (1 = no anti-aliasing, 3 = 9 rays per pixel).
    pub supersample: u32,
    /// Margin around the projected objects' bounding boxes (px).
    pub roi_margin_px: f64,
    /// What to draw outside the regions of interest.
    pub outside: Outside,
}

impl Default for RenderSettings {
    /// 3 × 3 supersampling in a 4 px margin, one ray per pixel elsewhere.
    fn default() -> Self {
        Self {
            supersample: 3,
            roi_margin_px: 4.0,
            outside: Outside::SingleSample,
        }
    }
}

/// An inclusive pixel rectangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Roi {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// Last column.
    pub x1: u32,
    /// Last row.
    pub y1: u32,
}

impl Roi {
    fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x0 && x <= self.x1 && y >= self.y0 && y <= self.y1
    }
}

/// Bounding box (with `margin_px`) of the projections of `points`, clipped to the image;
/// `None` if no point projects or the box misses the image.
pub fn bounding_roi<M: RayModel>(
    model: &M,
    points: &[Vector3<f64>],
    margin_px: f64,
) -> Option<Roi> {
    let (w, h) = model.image_size();
    let px: Vec<Vector2<f64>> = points.iter().filter_map(|p| model.pixel(p)).collect();
    if px.is_empty() || px.len() < points.len() {
        // A corner that does not project: cannot bound reliably, take the whole image.
        return (!px.is_empty()).then_some(Roi {
            x0: 0,
            y0: 0,
            x1: w.saturating_sub(1),
            y1: h.saturating_sub(1),
        });
    }
    let (mut lo, mut hi) = (px[0], px[0]);
    for p in &px {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let x0 = (lo.x - margin_px).floor().max(0.0);
    let y0 = (lo.y - margin_px).floor().max(0.0);
    let x1 = (hi.x + margin_px).ceil().min(f64::from(w) - 1.0);
    let y1 = (hi.y + margin_px).ceil().min(f64::from(h) - 1.0);
    (x0 <= x1 && y0 <= y1).then_some(Roi {
        x0: x0 as u32,
        y0: y0 as u32,
        x1: x1 as u32,
        y1: y1 as u32,
    })
}

/// The single-ray image of a scene's static part (background and sky), and what it was traced
/// for.
struct StaticImage {
    background: Option<Background>,
    sky: f64,
    values: Vec<f64>,
}

/// Most sub-pixel rays a renderer keeps (64 bytes each: 640 × 480 at 3 × 3 is 2.8 M, 177 MB of
/// address space, of which only the pages the regions of interest touched are ever used).
const MAX_KEPT_RAYS: usize = 1 << 24;

/// Renders scenes for one camera model; keeps the image of the static background and the rays
/// of the sub-pixels it has traced.
pub struct Renderer<M: RayModel> {
    model: M,
    settings: RenderSettings,
    static_image: Option<StaticImage>,
    /// How many times the static image was traced (changes when the background does).
    static_generation: u64,
    /// Sub-pixel rays, `[origin, direction, background t, background reflectance]`: the first
    /// six zero when not traced yet, NaN where the model has no ray (a direction is a unit
    /// vector, never zero); the last two zero when the background was not met yet, t = −1
    /// where the ray misses it (a hit has t > 0). Empty until first needed, and when the image
    /// has more sub-pixels than [`MAX_KEPT_RAYS`].
    rays: Vec<[f64; 8]>,
    /// The background the kept background hits are of.
    rays_background: Option<Background>,
}

impl<M: RayModel> Renderer<M> {
    /// A renderer for `model`.
    pub fn new(model: M, settings: RenderSettings) -> Self {
        Self {
            model,
            settings,
            static_image: None,
            static_generation: 0,
            rays: Vec::new(),
            rays_background: None,
        }
    }

    /// Changes whenever the static image (what is drawn outside the regions of interest) does:
    /// what a cache of something computed from [`Self::static_reflectance`] compares.
    pub fn static_generation(&self) -> u64 {
        self.static_generation
    }

    /// What this renderer draws outside the regions of interest (row-major reflectance, `w·h`
    /// values) for the background and sky of the last scene rendered: the kept single-ray image,
    /// or the flat value.
    pub fn static_reflectance(&self) -> Vec<f64> {
        let (w, h) = self.model.image_size();
        let n = (w * h) as usize;
        match (self.settings.outside, &self.static_image) {
            (Outside::Flat(v), _) => vec![v; n],
            (Outside::SingleSample, Some(s)) => s.values.clone(),
            (Outside::SingleSample, None) => vec![0.0; n],
        }
    }

    /// The camera model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The regions of interest of `scene`: fiducial plate and target board.
    pub fn rois(&self, scene: &Scene) -> Vec<Roi> {
        let m = self.settings.roi_margin_px;
        let mut out = Vec::new();
        if let Some(f) = &scene.fiducial {
            out.extend(bounding_roi(&self.model, &f.plate_corners(), m));
        }
        if let Some(b) = &scene.board {
            out.extend(bounding_roi(&self.model, &b.corners(), m));
        }
        out
    }

    /// What sub-pixel `(i, j)` of pixel `(x, y)` at `n × n` sub-pixels sees of `scene`, `None`
    /// where the model has no ray; its ray and background hit from the kept ones, or traced and
    /// kept (valid for the background of [`Self::rays_background`]).
    fn sub_pixel_shade(
        &mut self,
        scene: &Scene,
        x: u32,
        y: u32,
        i: u32,
        j: u32,
        n: u32,
    ) -> Option<f64> {
        let q = Vector2::new(
            f64::from(x) - 0.5 + (f64::from(i) + 0.5) / f64::from(n),
            f64::from(y) - 0.5 + (f64::from(j) + 0.5) / f64::from(n),
        );
        let (w, h) = self.model.image_size();
        let count = w as usize * h as usize * (n * n) as usize;
        if count > MAX_KEPT_RAYS {
            let (o, d) = self.model.ray(&q)?;
            return Some(scene.shade(&o, &d));
        }
        if self.rays.len() != count {
            // Zeroed memory: the pages are only mapped when a region of interest reaches them.
            self.rays = vec![[0.0; 8]; count];
        }
        let idx = ((y as usize * w as usize + x as usize) * n as usize + j as usize) * n as usize
            + i as usize;
        let mut kept = self.rays[idx];
        if kept[..6] == [0.0; 6] {
            match self.model.ray(&q) {
                Some((o, d)) => kept[..6].copy_from_slice(&[o.x, o.y, o.z, d.x, d.y, d.z]),
                None => kept[..6].copy_from_slice(&[f64::NAN; 6]),
            }
        }
        if kept[3].is_nan() {
            self.rays[idx] = kept;
            return None;
        }
        let o = Vector3::new(kept[0], kept[1], kept[2]);
        let d = Vector3::new(kept[3], kept[4], kept[5]);
        let background = if kept[6] == 0.0 && kept[7] == 0.0 {
            let hit = scene.background_hit(&o, &d);
            (kept[6], kept[7]) = hit.unwrap_or((-1.0, 0.0));
            hit
        } else if kept[6] < 0.0 {
            None
        } else {
            Some((kept[6], kept[7]))
        };
        self.rays[idx] = kept;
        Some(scene.shade_over(&o, &d, background))
    }

    fn supersampled(&mut self, scene: &Scene, x: u32, y: u32) -> f64 {
        let n = self.settings.supersample.max(1);
        let mut sum = 0.0;
        let mut count = 0u32;
        for j in 0..n {
            for i in 0..n {
                if let Some(v) = self.sub_pixel_shade(scene, x, y, i, j, n) {
                    sum += v;
                    count += 1;
                }
            }
        }
        if count == 0 {
            scene.sky
        } else {
            sum / f64::from(count)
        }
    }

    /// Trace the pixel centres against the background and sky of `scene`, unless the kept
    /// image was traced for the same ones.
    fn ensure_static_image(&mut self, scene: &Scene) {
        if matches!(&self.static_image,
            Some(s) if s.background == scene.background && s.sky == scene.sky)
        {
            return;
        }
        let backdrop = Scene {
            fiducial: None,
            board: None,
            background: scene.background.clone(),
            sky: scene.sky,
        };
        let (w, h) = self.model.image_size();
        let mut values = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                let q = Vector2::new(f64::from(x), f64::from(y));
                values.push(
                    self.model
                        .ray(&q)
                        .map(|(o, d)| backdrop.shade(&o, &d))
                        .unwrap_or(backdrop.sky),
                );
            }
        }
        self.static_image = Some(StaticImage {
            background: backdrop.background,
            sky: backdrop.sky,
            values,
        });
        self.static_generation += 1;
    }

    /// Reflectance image of `scene` (row-major, `w·h` values in 0…1).
    pub fn render(&mut self, scene: &Scene) -> Vec<f64> {
        let mut out = Vec::new();
        self.render_with_rois(scene, &mut out);
        out
    }

    /// [`Self::render`] into `out` (resized to the image), returning the regions of interest
    /// drawn: outside them the image is [`Self::static_reflectance`]. A camera taking frame
    /// after frame reuses one buffer: a fresh 2.4 MB image a frame cost a study a tenth of its
    /// time in page faults.
    pub fn render_with_rois(&mut self, scene: &Scene, out: &mut Vec<f64>) -> Vec<Roi> {
        let (w, h) = self.model.image_size();
        let rois = self.rois(scene);
        if self.rays_background != scene.background {
            // The kept background hits are of another background: trace again.
            self.rays = Vec::new();
            self.rays_background = scene.background.clone();
        }
        if self.settings.outside == Outside::SingleSample {
            self.ensure_static_image(scene);
        }
        // The static image everywhere, then the regions of interest drawn over it.
        let n = (w * h) as usize;
        match (self.settings.outside, &self.static_image) {
            (Outside::SingleSample, Some(s)) if s.values.len() == n => {
                out.clear();
                out.extend_from_slice(&s.values);
            }
            (Outside::SingleSample, _) => {
                out.clear();
                out.resize(n, scene.sky);
            }
            (Outside::Flat(v), _) => {
                out.clear();
                out.resize(n, v);
            }
        }
        for (k, roi) in rois.iter().enumerate() {
            for y in roi.y0..=roi.y1.min(h.saturating_sub(1)) {
                for x in roi.x0..=roi.x1.min(w.saturating_sub(1)) {
                    // A pixel of two regions is drawn once.
                    if rois[..k].iter().any(|r| r.contains(x, y)) {
                        continue;
                    }
                    out[(y * w + x) as usize] = self.supersampled(scene, x, y);
                }
            }
        }
        rois
    }
}

#[cfg(test)]
#[path = "raster_tests.rs"]
mod tests;
