//! Waiting for auto exposure to settle before the first sample (and after a reopen).
//!
//! A camera that has just started streaming under auto exposure brightens or darkens over its
//! first second or so. [`Settle::Brightness`] reads frames until the mean brightness of the
//! last `window` frames stays within `tolerance` grey levels; [`Settle::Frames`] skips a fixed
//! number of frames instead (from the rig's `settle_frames`). With manual exposure nothing
//! needs to settle ([`Settle::Off`]).

use image::GrayImage;

/// How to wait for a camera's exposure to settle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Settle {
    /// Do not wait (manual exposure).
    Off,
    /// Skip this many frames.
    Frames(u32),
    /// Wait until the mean brightness of `window` consecutive frames spans at most
    /// `tolerance` grey levels; fail after `max_frames`.
    Brightness {
        /// Largest spread of the means (grey levels, 0..255).
        tolerance: f64,
        /// Consecutive frames compared.
        window: u32,
        /// Frames read at most before the camera counts as unsettled.
        max_frames: u32,
    },
}

impl Settle {
    /// The default wait under auto exposure: 5 frames within 1.5 grey levels, at most 150
    /// frames (5 s at 30 fps).
    pub fn auto_exposure() -> Self {
        Settle::Brightness {
            tolerance: 1.5,
            window: 5,
            max_frames: 150,
        }
    }
}

/// The mean grey level of an image, from every 4th pixel of every 4th row.
pub fn mean_brightness(image: &GrayImage) -> f64 {
    let (w, h) = image.dimensions();
    let (mut sum, mut n) = (0u64, 0u64);
    for y in (0..h).step_by(4) {
        for x in (0..w).step_by(4) {
            sum += u64::from(image.get_pixel(x, y).0[0]);
            n += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        sum as f64 / n as f64
    }
}

/// The state of one wait.
#[derive(Debug, Clone)]
pub(super) struct Settler {
    settle: Settle,
    seen: u32,
    means: Vec<f64>,
}

/// What one more frame told.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum SettleStep {
    /// Settled: this frame may be used.
    Settled,
    /// Not yet.
    Waiting,
    /// Not settled within the allowed frames.
    GaveUp,
}

impl Settler {
    pub(super) fn new(settle: Settle) -> Self {
        Settler {
            settle,
            seen: 0,
            means: Vec::new(),
        }
    }

    /// Frames read so far.
    pub(super) fn seen(&self) -> u32 {
        self.seen
    }

    /// The spread of the last window's means (grey levels), for messages.
    pub(super) fn spread(&self) -> f64 {
        let (lo, hi) = self
            .means
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &m| {
                (lo.min(m), hi.max(m))
            });
        if self.means.is_empty() {
            0.0
        } else {
            hi - lo
        }
    }

    pub(super) fn feed(&mut self, image: &GrayImage) -> SettleStep {
        self.seen += 1;
        match self.settle {
            Settle::Off => SettleStep::Settled,
            Settle::Frames(n) => {
                if self.seen > n {
                    SettleStep::Settled
                } else {
                    SettleStep::Waiting
                }
            }
            Settle::Brightness {
                tolerance,
                window,
                max_frames,
            } => {
                self.means.push(mean_brightness(image));
                let window = window.max(2) as usize;
                if self.means.len() > window {
                    self.means.remove(0);
                }
                if self.means.len() == window && self.spread() <= tolerance {
                    SettleStep::Settled
                } else if self.seen >= max_frames {
                    SettleStep::GaveUp
                } else {
                    SettleStep::Waiting
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    fn grey(v: u8) -> GrayImage {
        GrayImage::from_pixel(8, 8, Luma([v]))
    }

    #[test]
    fn brightness_settles_once_a_window_is_steady() {
        let mut s = Settler::new(Settle::Brightness {
            tolerance: 1.0,
            window: 3,
            max_frames: 50,
        });
        // Auto exposure ramping up, then steady at 120 ± 0.5.
        let ramp = [20u8, 60, 90, 110, 118, 120, 121, 120];
        let steps: Vec<SettleStep> = ramp.iter().map(|&v| s.feed(&grey(v))).collect();
        assert_eq!(
            steps[..6]
                .iter()
                .filter(|&&x| x == SettleStep::Settled)
                .count(),
            0
        );
        assert_eq!(steps[6], SettleStep::Waiting); // 118, 120, 121: spread 3
        assert_eq!(steps[7], SettleStep::Settled); // 120, 121, 120
        assert_eq!(s.seen(), 8);
    }

    #[test]
    fn a_flickering_camera_gives_up() {
        let mut s = Settler::new(Settle::Brightness {
            tolerance: 1.0,
            window: 3,
            max_frames: 10,
        });
        let last = (0..10)
            .map(|i: u32| s.feed(&grey(if i.is_multiple_of(2) { 100 } else { 110 })))
            .last();
        assert_eq!(last, Some(SettleStep::GaveUp));
        assert!((s.spread() - 10.0).abs() < 1e-9);
    }

    #[test]
    fn skipping_frames_counts_them() {
        let mut s = Settler::new(Settle::Frames(2));
        assert_eq!(s.feed(&grey(0)), SettleStep::Waiting);
        assert_eq!(s.feed(&grey(0)), SettleStep::Waiting);
        assert_eq!(s.feed(&grey(0)), SettleStep::Settled);
        assert_eq!(
            Settler::new(Settle::Off).feed(&grey(0)),
            SettleStep::Settled
        );
    }
}
