//! Error statistics as the paper reports them: count, mean, 3σ, max.

use serde::Serialize;

/// Summary of a set of terminal errors (mm).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Number of errors.
    pub count: usize,
    /// Mean (mm).
    pub mean_mm: f64,
    /// Three times the sample standard deviation (mm); 0 for fewer than two errors.
    pub sigma3_mm: f64,
    /// Largest error (mm).
    pub max_mm: f64,
}

impl ErrorStats {
    /// Statistics of `errors_mm`; all zero when empty.
    pub fn of(errors_mm: &[f64]) -> Self {
        let n = errors_mm.len();
        if n == 0 {
            return Self {
                count: 0,
                mean_mm: 0.0,
                sigma3_mm: 0.0,
                max_mm: 0.0,
            };
        }
        let mean = errors_mm.iter().sum::<f64>() / n as f64;
        let var = if n > 1 {
            errors_mm.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        Self {
            count: n,
            mean_mm: mean,
            sigma3_mm: 3.0 * var.sqrt(),
            max_mm: errors_mm.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        let s = ErrorStats::of(&[1.0, 2.0, 3.0, 6.0]);
        assert_eq!(s.count, 4);
        assert_eq!(s.mean_mm, 3.0);
        assert!((s.sigma3_mm - 3.0 * (14.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(s.max_mm, 6.0);
        assert_eq!(ErrorStats::of(&[]).count, 0);
        assert_eq!(ErrorStats::of(&[2.5]).sigma3_mm, 0.0);
    }
}
