//! Changing a model's world length unit (spec pitfall P9).

use super::CameraModel;
use crate::error::{HipsError, Result};

impl CameraModel {
    /// The same camera with world lengths multiplied by `factor`: C and E scale, A, H, V, O
    /// and R do not (spec P9). `factor` = 0.01 turns a cm model into a metre model. Pixels
    /// are unchanged for points scaled by the same factor.
    pub fn scale_world(&self, factor: f64) -> Result<CameraModel> {
        if !factor.is_finite() || factor <= 0.0 {
            return Err(HipsError::InvalidModel {
                reason: format!("world scale factor must be finite and positive, got {factor}"),
            });
        }
        let mut m = self.clone();
        m.c *= factor;
        m.e *= factor;
        Ok(m)
    }
}
