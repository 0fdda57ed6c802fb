//! Robust losses (applied by iteratively reweighted least squares) and k·MAD outlier
//! rejection for the camera fits.

use serde::{Deserialize, Serialize};

use crate::error::{HipsError, Result};

/// Loss on each sample's pixel residual norm e (px). IRLS multiplies a sample's weight by
/// ρ′(e)/e.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RobustLoss {
    /// Plain least squares (the paper's).
    Squared,
    /// Huber: quadratic up to `k_px`, linear beyond.
    Huber {
        /// Corner of the loss (px).
        k_px: f64,
    },
    /// Cauchy (Lorentzian): ρ = k²/2 · ln(1 + (e/k)²).
    Cauchy {
        /// Scale of the loss (px).
        k_px: f64,
    },
}

impl RobustLoss {
    /// Refuse non-finite or non-positive scales.
    pub fn validate(&self) -> Result<()> {
        match *self {
            RobustLoss::Squared => Ok(()),
            RobustLoss::Huber { k_px } | RobustLoss::Cauchy { k_px } => {
                if !k_px.is_finite() {
                    return Err(HipsError::NotFinite {
                        what: "robust loss k_px".into(),
                        value: k_px,
                    });
                }
                if k_px <= 0.0 {
                    return Err(HipsError::InvalidSetting {
                        what: "robust loss k_px".into(),
                        reason: format!("{k_px} must be > 0"),
                    });
                }
                Ok(())
            }
        }
    }

    /// The IRLS weight ρ′(e)/e of a residual norm `e_px` (px), in (0, 1].
    pub fn irls_weight(&self, e_px: f64) -> f64 {
        match *self {
            RobustLoss::Squared => 1.0,
            RobustLoss::Huber { k_px } => {
                if e_px <= k_px {
                    1.0
                } else {
                    k_px / e_px
                }
            }
            RobustLoss::Cauchy { k_px } => 1.0 / (1.0 + (e_px / k_px).powi(2)),
        }
    }
}

/// Outlier rejection by the median absolute deviation of the residual norms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OutlierRejection {
    /// A sample is rejected when its residual norm exceeds median + k · 1.4826 · MAD.
    pub k: f64,
    /// Never reject a sample whose residual norm is below this (px): keeps exact data exact.
    pub min_residual_px: f64,
    /// Rounds of fit → reject → refit at most.
    pub max_rounds: usize,
}

impl Default for OutlierRejection {
    fn default() -> Self {
        Self {
            k: 4.0,
            min_residual_px: 0.5,
            max_rounds: 3,
        }
    }
}

impl OutlierRejection {
    /// Refuse non-finite or non-positive thresholds.
    pub fn validate(&self) -> Result<()> {
        for (what, v) in [
            ("outlier rejection k", self.k),
            ("outlier rejection min_residual_px", self.min_residual_px),
        ] {
            if !v.is_finite() {
                return Err(HipsError::NotFinite {
                    what: what.into(),
                    value: v,
                });
            }
            if v < 0.0 {
                return Err(HipsError::InvalidSetting {
                    what: what.into(),
                    reason: format!("{v} is negative"),
                });
            }
        }
        Ok(())
    }

    /// Indices (into `residuals_px`) of the outliers: norm > median + k·1.4826·MAD and
    /// > `min_residual_px`.
    pub fn outliers(&self, residuals_px: &[f64]) -> Vec<usize> {
        if residuals_px.len() < 3 {
            return Vec::new();
        }
        let med = median(residuals_px);
        let dev: Vec<f64> = residuals_px.iter().map(|e| (e - med).abs()).collect();
        let mad = median(&dev);
        let limit = (med + self.k * 1.4826 * mad).max(self.min_residual_px);
        residuals_px
            .iter()
            .enumerate()
            .filter(|(_, e)| **e > limit)
            .map(|(i, _)| i)
            .collect()
    }
}

/// Median of finite values (mean of the middle two for an even count; 0 for none).
pub fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn irls_weights() {
        let h = RobustLoss::Huber { k_px: 2.0 };
        assert_eq!(h.irls_weight(1.0), 1.0);
        assert_eq!(h.irls_weight(4.0), 0.5);
        let c = RobustLoss::Cauchy { k_px: 1.0 };
        assert!((c.irls_weight(1.0) - 0.5).abs() < 1e-15);
        assert!(RobustLoss::Huber { k_px: 0.0 }.validate().is_err());
    }

    #[test]
    fn mad_rejects_the_gross_error_only() {
        let mut r: Vec<f64> = (0..20).map(|i| 0.3 + 0.02 * i as f64).collect();
        r.push(15.0);
        let o = OutlierRejection::default().outliers(&r);
        assert_eq!(o, vec![20]);
        assert_eq!(median(&[3.0, 1.0, 2.0, 10.0]), 2.5);
    }
}
