//! The blob tracker: search, shape checks and the sub-pixel centre.

use hips::hardware::{Detection, FiducialTracker};
use image::GrayImage;
use nalgebra::{Matrix3, Vector2, Vector3};
use tracing::debug;

use super::components::{Component, Labeller};
use super::threshold::{local_mean_threshold, IntegralImage};
use super::{BlobPolarity, Rect};
use crate::VisionError;

/// Settings of a [`BlobTracker`]. Lengths in px, intensities in grey levels (0–255).
#[derive(Debug, Clone, PartialEq)]
pub struct BlobConfig {
    /// Dark disc on a light plate, or bright spot on a dark background.
    pub polarity: BlobPolarity,
    /// Side (px, odd, ≥ 3) of the box whose mean is the local threshold level. Make it at
    /// least ~2.5 blob diameters, so the mean is dominated by the background.
    pub window_px: u32,
    /// A pixel is foreground when it is this many grey levels beyond the local mean.
    pub offset: f64,
    /// Smallest blob area (px²) considered.
    pub min_area_px: u64,
    /// Largest blob area (px²) accepted.
    pub max_area_px: u64,
    /// Smallest roundness √(λmin/λmax) of the second moments (1 = circle; a disc seen at 60°
    /// from its normal gives 0.5).
    pub min_roundness: f64,
    /// Accepted range of the fill ratio: area / (π·a·b) of the moment ellipse (1 for a filled
    /// ellipse; a ring of thickness t and radius r gives t/r).
    pub fill_range: (f64, f64),
    /// Smallest contrast (grey levels) between the blob's interior and its local background.
    pub min_contrast: f64,
    /// Half side (px) of the region searched around a predicted location first.
    pub roi_half_size_px: f64,
    /// Margin (px) beyond the blob's semi-major axis included in the centroid window; should
    /// cover the blur of the edge (≥ 3σ of the optics' blur).
    pub edge_margin_px: f64,
}

impl Default for BlobConfig {
    fn default() -> Self {
        BlobConfig {
            polarity: BlobPolarity::Dark,
            window_px: 41,
            offset: 20.0,
            min_area_px: 12,
            max_area_px: 40_000,
            min_roundness: 0.5,
            fill_range: (0.8, 1.25),
            min_contrast: 40.0,
            roi_half_size_px: 40.0,
            edge_margin_px: 3.0,
        }
    }
}

impl BlobConfig {
    /// Check every setting; NaN and infinity are refused.
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad = |field, value: String, reason| {
            Err(VisionError::InvalidConfig {
                field,
                value,
                reason,
            })
        };
        if self.window_px < 3 || self.window_px.is_multiple_of(2) {
            return bad(
                "window_px",
                self.window_px.to_string(),
                "must be odd and >= 3",
            );
        }
        if !(self.offset.is_finite() && self.offset >= 0.0) {
            return bad("offset", self.offset.to_string(), "must be finite and >= 0");
        }
        if self.min_area_px < 3 || self.max_area_px < self.min_area_px {
            return bad(
                "min_area_px",
                format!("{}..{}", self.min_area_px, self.max_area_px),
                "need 3 <= min_area_px <= max_area_px",
            );
        }
        if !(0.0..=1.0).contains(&self.min_roundness) {
            return bad(
                "min_roundness",
                self.min_roundness.to_string(),
                "must be in 0..=1",
            );
        }
        let (f0, f1) = self.fill_range;
        if !(f0.is_finite() && f1.is_finite() && 0.0 <= f0 && f0 <= f1) {
            return bad(
                "fill_range",
                format!("{f0}..{f1}"),
                "need finite 0 <= low <= high",
            );
        }
        if !(self.min_contrast.is_finite() && self.min_contrast > 0.0) {
            return bad(
                "min_contrast",
                self.min_contrast.to_string(),
                "must be finite and > 0",
            );
        }
        if !(self.roi_half_size_px.is_finite() && self.roi_half_size_px >= 1.0) {
            return bad(
                "roi_half_size_px",
                self.roi_half_size_px.to_string(),
                "must be finite and >= 1",
            );
        }
        if !(self.edge_margin_px.is_finite() && self.edge_margin_px >= 1.0) {
            return bad(
                "edge_margin_px",
                self.edge_margin_px.to_string(),
                "must be finite and >= 1",
            );
        }
        Ok(())
    }
}

/// Why a candidate region was not accepted; `at` is its binary centroid (px).
#[derive(Debug, Clone, PartialEq)]
pub enum BlobRejection {
    /// More pixels than [`BlobConfig::max_area_px`].
    TooLarge {
        /// Area (px²).
        area: u64,
        /// Limit (px²).
        max: u64,
        /// Where (px).
        at: [f64; 2],
    },
    /// Touches the edge of the searched region, or its background ring leaves the image: the
    /// centroid would be truncated.
    AtEdge {
        /// Where (px).
        at: [f64; 2],
    },
    /// Too elongated.
    NotRound {
        /// √(λmin/λmax).
        roundness: f64,
        /// Limit.
        min: f64,
        /// Where (px).
        at: [f64; 2],
    },
    /// Area does not fill its moment ellipse (a ring, a C, a cluster) or overfills it.
    BadFill {
        /// area / (π·a·b).
        fill: f64,
        /// Accepted range.
        range: (f64, f64),
        /// Where (px).
        at: [f64; 2],
    },
    /// Interior too close to the local background.
    LowContrast {
        /// Contrast (grey levels).
        contrast: f64,
        /// Limit.
        min: f64,
        /// Where (px).
        at: [f64; 2],
    },
}

/// What the last search saw.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BlobStats {
    /// A region of interest around the prediction was searched.
    pub searched_roi: bool,
    /// The region of interest gave nothing and the whole image was searched.
    pub fell_back: bool,
    /// Components at least `min_area_px` large.
    pub candidates: usize,
    /// Components smaller than `min_area_px` (noise specks), not listed in `rejected`.
    pub too_small: usize,
    /// Accepted blobs in the last region searched.
    pub accepted: usize,
    /// One entry per rejected candidate.
    pub rejected: Vec<BlobRejection>,
}

/// Finds one round blob (dark disc or bright LED) with a sub-pixel centre.
///
/// **Centre estimate.** The intensity-weighted centroid of the background-subtracted image
/// over a disc-shaped window around the blob: a plane is fitted to a ring of background
/// pixels just outside the window (so a lighting gradient does not pull the centre), each
/// pixel's weight is its signal divided by the blob's interior signal, clipped to 0..1, and the
/// centre is the weighted mean of the pixel centres; done twice, re-centring the window. The
/// signal of a dark print is relative, (background − I) / background, because a print
/// reflects a fixed fraction of whatever light falls on it; that of a bright source is
/// absolute, I − background, because it adds light. So under uneven light the weights stay
/// flat over the blob and do not lean towards the brighter side. Chosen over an ellipse fit to edge points because the blur of the optics is
/// symmetric and linear, so the weighted centroid of a blurred, anti-aliased disc is its true
/// centre whatever the blur, with no edge detector and no threshold bias; noise averages over
/// all the blob's pixels. (Under perspective the centre of the imaged ellipse is not the image
/// of the disc's centre; that offset belongs to the camera geometry, not to this tracker.)
///
/// **Output.** [`Detection`] with `id: None`, `corners: None`, `margin` = contrast (grey
/// levels), `center` in the project's pixel convention.
#[derive(Debug, Clone)]
pub struct BlobTracker {
    config: BlobConfig,
    integral: IntegralImage,
    mask: Vec<u8>,
    labeller: Labeller,
    stats: BlobStats,
}

/// A region that passed the moment checks, refined to sub-pixel.
struct Refined {
    center: Vector2<f64>,
    contrast: f64,
}

impl BlobTracker {
    /// A tracker with these settings (validated).
    pub fn new(config: BlobConfig) -> Result<Self, VisionError> {
        config.validate()?;
        Ok(BlobTracker {
            config,
            integral: IntegralImage::default(),
            mask: Vec::new(),
            labeller: Labeller::default(),
            stats: BlobStats::default(),
        })
    }

    /// The settings in use.
    pub fn config(&self) -> &BlobConfig {
        &self.config
    }

    /// What the last call of [`BlobTracker::detect_all`] or `find` saw.
    pub fn last_stats(&self) -> &BlobStats {
        &self.stats
    }

    /// Every accepted blob in the whole image.
    pub fn detect_all(&mut self, image: &GrayImage) -> Result<Vec<Detection>, VisionError> {
        check_image(image)?;
        self.stats = BlobStats::default();
        let whole = Rect {
            x: 0,
            y: 0,
            w: image.width(),
            h: image.height(),
        };
        Ok(self.search(image, whole))
    }

    /// Accepted blobs inside `rect`; appends to the stats.
    fn search(&mut self, image: &GrayImage, rect: Rect) -> Vec<Detection> {
        let (iw, ih) = image.dimensions();
        let cfg = &self.config;
        let grown = rect.grown(cfg.window_px / 2 + 1, iw, ih);
        self.integral.compute(image, grown);
        local_mean_threshold(
            image,
            &self.integral,
            rect,
            cfg.window_px,
            cfg.offset,
            cfg.polarity,
            &mut self.mask,
        );
        let mut too_small = 0;
        let comps = self
            .labeller
            .components(&self.mask, rect, cfg.min_area_px, &mut too_small);
        self.stats.too_small += too_small;
        self.stats.candidates += comps.len();
        let mut out = Vec::new();
        for c in &comps {
            match self.check(image, c) {
                Ok(r) => out.push(Detection {
                    id: None,
                    center: r.center,
                    corners: None,
                    margin: r.contrast,
                }),
                Err(why) => {
                    debug!(?why, "blob candidate rejected");
                    self.stats.rejected.push(why);
                }
            }
        }
        self.stats.accepted = out.len();
        out
    }

    /// Shape checks and sub-pixel refinement of one component.
    fn check(&self, image: &GrayImage, c: &Component) -> Result<Refined, BlobRejection> {
        let cfg = &self.config;
        let at = [c.mean.0, c.mean.1];
        if c.area > cfg.max_area_px {
            return Err(BlobRejection::TooLarge {
                area: c.area,
                max: cfg.max_area_px,
                at,
            });
        }
        if c.touches_edge {
            return Err(BlobRejection::AtEdge { at });
        }
        let (xx, xy, yy) = c.cov;
        let half_tr = (xx + yy) / 2.0;
        let disc = ((xx - yy).powi(2) / 4.0 + xy * xy).sqrt();
        let (l_max, l_min) = (half_tr + disc, (half_tr - disc).max(0.0));
        let roundness = if l_max > 0.0 {
            (l_min / l_max).sqrt()
        } else {
            0.0
        };
        if roundness < cfg.min_roundness {
            return Err(BlobRejection::NotRound {
                roundness,
                min: cfg.min_roundness,
                at,
            });
        }
        // A filled ellipse with semi-axes a, b has moments a²/4, b²/4 and area πab.
        let fill = c.area as f64 / (4.0 * std::f64::consts::PI * (l_max * l_min).sqrt());
        if !(cfg.fill_range.0..=cfg.fill_range.1).contains(&fill) {
            return Err(BlobRejection::BadFill {
                fill,
                range: cfg.fill_range,
                at,
            });
        }
        let semi_major = 2.0 * l_max.sqrt() + 0.5;
        let r = refine(
            image,
            Vector2::new(c.mean.0, c.mean.1),
            semi_major,
            cfg.edge_margin_px,
            cfg.polarity,
        )
        .ok_or(BlobRejection::AtEdge { at })?;
        if r.contrast < cfg.min_contrast {
            return Err(BlobRejection::LowContrast {
                contrast: r.contrast,
                min: cfg.min_contrast,
                at,
            });
        }
        Ok(r)
    }
}

fn check_image(image: &GrayImage) -> Result<(), VisionError> {
    let (w, h) = image.dimensions();
    if w < 3 || h < 3 {
        return Err(VisionError::BadImage {
            width: w,
            height: h,
            reason: "smaller than 3x3 px",
        });
    }
    Ok(())
}

/// Ring width (px) of the background plane fit.
const RING_PX: f64 = 3.0;

/// The weighted centroid (see [`BlobTracker`]); `None` when the window and its background ring
/// do not fit in the image or the weights vanish.
fn refine(
    image: &GrayImage,
    start: Vector2<f64>,
    semi_major: f64,
    margin: f64,
    polarity: BlobPolarity,
) -> Option<Refined> {
    let (iw, ih) = image.dimensions();
    let sign = match polarity {
        BlobPolarity::Dark => 1.0,
        BlobPolarity::Bright => -1.0,
    };
    let window = semi_major + margin;
    let outer = window + RING_PX;
    let inner = (0.5 * semi_major).max(1.0);
    let px = |x: i64, y: i64| f64::from(image.as_raw()[y as usize * iw as usize + x as usize]);
    let mut center = start;
    let mut contrast = 0.0;
    for _ in 0..2 {
        let (x0, x1) = ((center.x - outer).floor(), (center.x + outer).ceil());
        let (y0, y1) = ((center.y - outer).floor(), (center.y + outer).ceil());
        if x0 < 0.0 || y0 < 0.0 || x1 > f64::from(iw) - 1.0 || y1 > f64::from(ih) - 1.0 {
            return None;
        }
        let (x0, x1, y0, y1) = (x0 as i64, x1 as i64, y0 as i64, y1 as i64);
        // Background plane I = p0 + p1·dx + p2·dy over the ring window..outer.
        let mut ata = Matrix3::<f64>::zeros();
        let mut atb = Vector3::<f64>::zeros();
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = Vector2::new(x as f64, y as f64) - center;
                let r = d.norm();
                if r > window && r <= outer {
                    let a = Vector3::new(1.0, d.x, d.y);
                    ata += a * a.transpose();
                    atb += a * px(x, y);
                }
            }
        }
        let plane = ata.lu().solve(&atb)?;
        let bg = |d: Vector2<f64>| plane[0] + plane[1] * d.x + plane[2] * d.y;
        // Signal of a pixel: a dark print reflects a fixed fraction of the local light, so its
        // signal is relative, (bg − I) / bg; a bright source adds light, so its signal is
        // absolute, I − bg. Either way the signal is constant over the blob under uneven light.
        let signal = |d: Vector2<f64>, i: f64| match polarity {
            BlobPolarity::Dark => {
                let b = bg(d);
                if b > 0.0 {
                    (b - i) / b
                } else {
                    0.0
                }
            }
            BlobPolarity::Bright => i - bg(d),
        };
        // Interior level: median signal inside half the semi-major axis.
        let mut interior = Vec::new();
        let mut interior_abs = Vec::new();
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = Vector2::new(x as f64, y as f64) - center;
                if d.norm() <= inner {
                    interior.push(signal(d, px(x, y)));
                    interior_abs.push(sign * (bg(d) - px(x, y)));
                }
            }
        }
        if interior.is_empty() {
            return None;
        }
        interior.sort_by(f64::total_cmp);
        interior_abs.sort_by(f64::total_cmp);
        let level = interior[interior.len() / 2];
        contrast = interior_abs[interior_abs.len() / 2];
        if level <= 0.0 || contrast <= 0.0 {
            return Some(Refined { center, contrast });
        }
        let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = Vector2::new(x as f64, y as f64) - center;
                if d.norm() <= window {
                    let w = (signal(d, px(x, y)) / level).clamp(0.0, 1.0);
                    sw += w;
                    sx += w * x as f64;
                    sy += w * y as f64;
                }
            }
        }
        if sw <= 0.0 {
            return None;
        }
        center = Vector2::new(sx / sw, sy / sw);
    }
    Some(Refined { center, contrast })
}

impl FiducialTracker for BlobTracker {
    type Error = VisionError;

    /// The one blob in the image: searched first in a square of half side
    /// `roi_half_size_px` around `predicted_px`, then in the whole image. `None` when no blob
    /// passes the checks; [`VisionError::Ambiguous`] when more than one does (in the region
    /// of interest, or in the whole image).
    fn find(
        &mut self,
        image: &GrayImage,
        predicted_px: Option<Vector2<f64>>,
    ) -> Result<Option<Detection>, Self::Error> {
        check_image(image)?;
        self.stats = BlobStats::default();
        let (w, h) = image.dimensions();
        let label = format!("{:?} blob", self.config.polarity).to_lowercase();
        let what = || label.clone();
        if let Some(p) = predicted_px {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(VisionError::NonFinitePrediction { x: p.x, y: p.y });
            }
            if let Some(roi) = Rect::around((p.x, p.y), self.config.roi_half_size_px, w, h) {
                if !roi.is_whole(w, h) {
                    self.stats.searched_roi = true;
                    let mut found = self.search(image, roi);
                    match found.len() {
                        0 => self.stats.fell_back = true,
                        1 => return Ok(found.pop()),
                        count => {
                            return Err(VisionError::Ambiguous {
                                count,
                                what: what(),
                            })
                        }
                    }
                }
            }
        }
        let whole = Rect { x: 0, y: 0, w, h };
        let mut found = self.search(image, whole);
        match found.len() {
            0 => Ok(None),
            1 => Ok(found.pop()),
            count => Err(VisionError::Ambiguous {
                count,
                what: what(),
            }),
        }
    }
}
