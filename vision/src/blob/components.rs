//! Connected components (8-connected) of a binary mask, with their image moments.

use super::Rect;

/// One connected foreground region and its moments, in image pixels.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Component {
    /// Number of pixels.
    pub(crate) area: u64,
    /// Centroid of the pixel centres (px).
    pub(crate) mean: (f64, f64),
    /// Central second moments (px²): (xx, xy, yy), each divided by the area.
    pub(crate) cov: (f64, f64, f64),
    /// Inclusive bounding box in image pixels: (x0, y0, x1, y1).
    pub(crate) bbox: (u32, u32, u32, u32),
    /// True when a pixel lies on the edge of the searched rectangle.
    pub(crate) touches_edge: bool,
}

/// Reused buffers for labelling.
#[derive(Debug, Default, Clone)]
pub(crate) struct Labeller {
    visited: Vec<bool>,
    stack: Vec<(u32, u32)>,
}

impl Labeller {
    /// All 8-connected components of `mask` (row-major over `rect`, non-zero = foreground)
    /// with at least `min_area` pixels; `too_small` counts the others.
    pub(crate) fn components(
        &mut self,
        mask: &[u8],
        rect: Rect,
        min_area: u64,
        too_small: &mut usize,
    ) -> Vec<Component> {
        let (w, h) = (rect.w, rect.h);
        self.visited.clear();
        self.visited.resize(mask.len(), false);
        let mut out = Vec::new();
        for start in 0..mask.len() {
            if mask[start] == 0 || self.visited[start] {
                continue;
            }
            self.visited[start] = true;
            self.stack.clear();
            self.stack
                .push(((start % w as usize) as u32, (start / w as usize) as u32));
            let (mut n, mut sx, mut sy, mut sxx, mut sxy, mut syy) =
                (0u64, 0.0, 0.0, 0.0, 0.0, 0.0);
            let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0u32, 0u32);
            while let Some((x, y)) = self.stack.pop() {
                n += 1;
                let (fx, fy) = (f64::from(x), f64::from(y));
                sx += fx;
                sy += fy;
                sxx += fx * fx;
                sxy += fx * fy;
                syy += fy * fy;
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x);
                y1 = y1.max(y);
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let (nx, ny) = (i64::from(x) + dx, i64::from(y) + dy);
                        if nx < 0 || ny < 0 || nx >= i64::from(w) || ny >= i64::from(h) {
                            continue;
                        }
                        let i = ny as usize * w as usize + nx as usize;
                        if mask[i] != 0 && !self.visited[i] {
                            self.visited[i] = true;
                            self.stack.push((nx as u32, ny as u32));
                        }
                    }
                }
            }
            if n < min_area {
                *too_small += 1;
                continue;
            }
            let nf = n as f64;
            let (mx, my) = (sx / nf, sy / nf);
            out.push(Component {
                area: n,
                mean: (mx + f64::from(rect.x), my + f64::from(rect.y)),
                cov: (sxx / nf - mx * mx, sxy / nf - mx * my, syy / nf - my * my),
                bbox: (x0 + rect.x, y0 + rect.y, x1 + rect.x, y1 + rect.y),
                touches_edge: x0 == 0 || y0 == 0 || x1 + 1 == w || y1 + 1 == h,
            });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_regions_and_a_speck() {
        // 8x6 mask: a 2x3 block, a diagonal pair (8-connected), a lone pixel at the edge.
        #[rustfmt::skip]
        let mask: Vec<u8> = vec![
            0,0,0,0,0,0,0,1,
            0,1,1,0,0,0,0,0,
            0,1,1,0,0,0,0,0,
            0,1,1,0,1,0,0,0,
            0,0,0,0,0,1,0,0,
            0,0,0,0,0,0,0,0,
        ];
        let rect = Rect {
            x: 10,
            y: 20,
            w: 8,
            h: 6,
        };
        let mut l = Labeller::default();
        let mut small = 0;
        let c = l.components(&mask, rect, 2, &mut small);
        assert_eq!(small, 1);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].area, 6);
        assert_eq!(c[0].mean, (11.5, 22.0));
        assert!((c[0].cov.0 - 0.25).abs() < 1e-12 && (c[0].cov.2 - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(c[0].bbox, (11, 21, 12, 23));
        assert!(!c[0].touches_edge);
        assert_eq!(c[1].area, 2);
        assert!((c[1].cov.1 - 0.25).abs() < 1e-12);
    }
}
