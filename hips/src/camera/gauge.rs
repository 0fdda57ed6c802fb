//! The r0 gauge (spec §8, Gauge 2): r0 is exactly redundant with a change of A, H and V.

use nalgebra::{Matrix3, Vector3};

use super::{CameraModel, ModelKind};

impl CameraModel {
    /// The same camera with r0 = 0: with `M = (1+r0)·I − r0·O·Oᵀ` and `k = |M·A|`,
    /// `(A, H, V) ← (M·A, M·H, M·V)/k` and `(r1, r2) ← (r1, r2)/(1 + r0)`; C, O and E are
    /// unchanged. Every pixel stays the same (to rounding); the new H′, V′ are in general very
    /// slightly skewed. A CAHV model, or one with r0 = 0 already, is returned unchanged.
    /// Requires `1 + r0 > 0` (a model with `1 + r0 ≤ 0` has no valid field; it is returned
    /// unchanged too).
    pub fn without_r0(&self) -> CameraModel {
        let r0 = self.r[0];
        if matches!(self.kind, ModelKind::Cahv) || r0 == 0.0 || 1.0 + r0 <= 0.0 {
            return self.clone();
        }
        let o = &self.o;
        let m = (1.0 + r0) * Matrix3::identity() - r0 * o * o.transpose();
        let ma = m * self.a;
        let k = ma.norm();
        let mut out = self.clone();
        out.a = ma / k;
        out.h = m * self.h / k;
        out.v = m * self.v / k;
        out.r = Vector3::new(0.0, self.r[1] / (1.0 + r0), self.r[2] / (1.0 + r0));
        out
    }
}
