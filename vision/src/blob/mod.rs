//! Blob fiducials: a dark disc on a light plate, or a bright LED on a dark background.
//!
//! Pipeline: local-mean threshold (integral image; copes with uneven lighting) →
//! 8-connected components → shape checks (area, elongation and fill from the second moments,
//! contrast) → sub-pixel centre by the intensity-weighted centroid of the background-subtracted
//! intensity (see [`BlobTracker`] for why). The search covers a region of interest around the
//! predicted location first and falls back to the whole image.

mod components;
mod threshold;
mod tracker;

pub use tracker::{BlobConfig, BlobRejection, BlobStats, BlobTracker};

/// Whether the blob is darker or brighter than its surroundings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BlobPolarity {
    /// A dark disc on a lighter background.
    #[default]
    Dark,
    /// A bright spot (LED, retro-reflector) on a darker background.
    Bright,
}

/// An axis-aligned rectangle of whole pixels: columns `x..x + w`, rows `y..y + h`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rect {
    /// First column.
    pub x: u32,
    /// First row.
    pub y: u32,
    /// Width (px).
    pub w: u32,
    /// Height (px).
    pub h: u32,
}

impl Rect {
    /// The rectangle around `center` (px) reaching `half` px each way, clipped to a
    /// `width`×`height` image; `None` when nothing of it is inside.
    pub fn around(center: (f64, f64), half: f64, width: u32, height: u32) -> Option<Rect> {
        let x0 = (center.0 - half).round().max(0.0);
        let y0 = (center.1 - half).round().max(0.0);
        let x1 = (center.0 + half).round().min(f64::from(width) - 1.0);
        let y1 = (center.1 + half).round().min(f64::from(height) - 1.0);
        if x1 < x0 || y1 < y0 {
            return None;
        }
        Some(Rect {
            x: x0 as u32,
            y: y0 as u32,
            w: (x1 - x0) as u32 + 1,
            h: (y1 - y0) as u32 + 1,
        })
    }

    /// Grown by `m` px on every side, clipped to a `width`×`height` image.
    pub fn grown(self, m: u32, width: u32, height: u32) -> Rect {
        let x = self.x.saturating_sub(m);
        let y = self.y.saturating_sub(m);
        let x1 = (self.x + self.w + m).min(width);
        let y1 = (self.y + self.h + m).min(height);
        Rect {
            x,
            y,
            w: x1 - x,
            h: y1 - y,
        }
    }

    /// True when this rectangle is the whole `width`×`height` image.
    pub fn is_whole(self, width: u32, height: u32) -> bool {
        self.x == 0 && self.y == 0 && self.w == width && self.h == height
    }
}
