//! One observation of the end-effector fiducial, and the checks every fit applies to its data.

use nalgebra::{Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{HipsError, Result};

/// One (nominal 3-D point, observed pixel) pair: the 5-D vector of the paper's §2.1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// The fiducial position by the nominal forward kinematics, world frame (m).
    pub point: Vector3<f64>,
    /// The observed fiducial pixel (px, project convention: 0-based, (0,0) the centre of the
    /// top-left pixel).
    pub pixel: Vector2<f64>,
    /// The sample's own weight W_i in eq. 1 (dimensionless, ≥ 0; 1 is the paper's default).
    /// Weight policies multiply it.
    pub weight: f64,
}

impl Sample {
    /// A sample with unit weight.
    pub fn new(point: Vector3<f64>, pixel: Vector2<f64>) -> Self {
        Self {
            point,
            pixel,
            weight: 1.0,
        }
    }

    /// The same sample with another weight.
    pub fn with_weight(mut self, weight: f64) -> Self {
        self.weight = weight;
        self
    }

    /// Refuse NaN/inf anywhere and negative weights; `index` names the sample in the error.
    pub fn validate(&self, index: usize) -> Result<()> {
        for (i, x) in self.point.iter().enumerate() {
            if !x.is_finite() {
                return Err(HipsError::NotFinite {
                    what: format!("sample {index} point[{i}]"),
                    value: *x,
                });
            }
        }
        for (i, x) in self.pixel.iter().enumerate() {
            if !x.is_finite() {
                return Err(HipsError::NotFinite {
                    what: format!("sample {index} pixel[{i}]"),
                    value: *x,
                });
            }
        }
        if !self.weight.is_finite() {
            return Err(HipsError::NotFinite {
                what: format!("sample {index} weight"),
                value: self.weight,
            });
        }
        if self.weight < 0.0 {
            return Err(HipsError::InvalidSetting {
                what: format!("sample {index} weight"),
                reason: format!("{} is negative", self.weight),
            });
        }
        Ok(())
    }
}

/// Validate every sample (see [`Sample::validate`]).
pub fn validate_samples(samples: &[Sample]) -> Result<()> {
    samples
        .iter()
        .enumerate()
        .try_for_each(|(i, s)| s.validate(i))
}

/// The shape of a point cloud: singular values of the centred cloud (m), largest first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudShape {
    /// Singular values of the centred N×3 point matrix (m), descending.
    pub singular_values: [f64; 3],
    /// The centroid (m, world frame).
    pub centroid: Vector3<f64>,
}

/// Relative singular value below which a cloud counts as flat (a line or a plane).
pub const FLAT_CLOUD_RATIO: f64 = 1e-6;

impl CloudShape {
    /// Shape of the points (any number, finite).
    pub fn of(points: &[Vector3<f64>]) -> Self {
        let n = points.len().max(1) as f64;
        let centroid = points.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
        let mut scatter = Matrix3::zeros();
        for p in points {
            let d = p - centroid;
            scatter += d * d.transpose();
        }
        let eig = scatter.symmetric_eigen();
        let mut s: Vec<f64> = eig.eigenvalues.iter().map(|e| e.max(0.0).sqrt()).collect();
        s.sort_by(|a, b| b.total_cmp(a));
        Self {
            singular_values: [s[0], s[1], s[2]],
            centroid,
        }
    }

    /// The points span a line or less (second singular value negligible).
    pub fn is_linear(&self) -> bool {
        self.singular_values[1] <= FLAT_CLOUD_RATIO * self.singular_values[0]
            || self.singular_values[0] == 0.0
    }

    /// The points span a plane or less (third singular value negligible).
    pub fn is_planar(&self) -> bool {
        self.singular_values[2] <= FLAT_CLOUD_RATIO * self.singular_values[0]
            || self.singular_values[0] == 0.0
    }
}

/// Check that the used samples (weight > 0) can determine `n_params` parameters: enough of
/// them (2·N > n_params, so the residual variance is defined), not on a line, and, when
/// `need_volume` (the intrinsics are fitted), not on a plane.
pub fn check_geometry(samples: &[Sample], n_params: usize, need_volume: bool) -> Result<()> {
    let points: Vec<Vector3<f64>> = samples
        .iter()
        .filter(|s| s.weight > 0.0)
        .map(|s| s.point)
        .collect();
    let n = points.len();
    if 2 * n <= n_params {
        return Err(HipsError::DegenerateData {
            reason: format!(
                "{n} samples with weight > 0 give {} residuals, need more than {n_params} for \
                 {n_params} parameters",
                2 * n
            ),
        });
    }
    let shape = CloudShape::of(&points);
    let [s0, s1, s2] = shape.singular_values;
    if shape.is_linear() {
        return Err(HipsError::DegenerateData {
            reason: format!(
                "the {n} sample points lie on a line (singular values of the centred cloud \
                 {s0:.3e}, {s1:.3e}, {s2:.3e} m)"
            ),
        });
    }
    if need_volume && shape.is_planar() {
        return Err(HipsError::DegenerateData {
            reason: format!(
                "the {n} sample points lie on a plane (singular values of the centred cloud \
                 {s0:.3e}, {s1:.3e}, {s2:.3e} m): intrinsics cannot be fitted from one planar view"
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_is_refused_with_its_place() {
        let s = Sample::new(Vector3::new(0.0, f64::NAN, 1.0), Vector2::zeros());
        let e = validate_samples(&[Sample::new(Vector3::zeros(), Vector2::zeros()), s]);
        let msg = e.unwrap_err().to_string();
        assert!(msg.contains("sample 1 point[1]"), "{msg}");
        let s = Sample::new(Vector3::zeros(), Vector2::zeros()).with_weight(-1.0);
        assert!(s.validate(0).is_err());
    }

    #[test]
    fn cloud_shapes() {
        let line: Vec<_> = (0..10)
            .map(|i| Vector3::new(1.0, 2.0, 3.0) * i as f64)
            .collect();
        assert!(CloudShape::of(&line).is_linear());
        let plane: Vec<_> = (0..10)
            .map(|i| Vector3::new(i as f64, (i * i) as f64, 2.0))
            .collect();
        let sh = CloudShape::of(&plane);
        assert!(!sh.is_linear() && sh.is_planar());
        let vol: Vec<_> = (0..10)
            .map(|i| Vector3::new(i as f64, (i * i) as f64, (i * i * i) as f64))
            .collect();
        assert!(!CloudShape::of(&vol).is_planar());
    }

    #[test]
    fn geometry_errors_name_the_cause() {
        let mk = |p: Vector3<f64>| Sample::new(p, Vector2::zeros());
        let few: Vec<_> = (0..3)
            .map(|i| mk(Vector3::new(i as f64, 1.0, (i * i) as f64)))
            .collect();
        let e = check_geometry(&few, 11, true).unwrap_err().to_string();
        assert!(e.contains("need more than 11"), "{e}");
        let line: Vec<_> = (0..20)
            .map(|i| mk(Vector3::new(i as f64, 0.0, 0.0)))
            .collect();
        let e = check_geometry(&line, 11, true).unwrap_err().to_string();
        assert!(e.contains("line"), "{e}");
        let plane: Vec<_> = (0..20)
            .map(|i| mk(Vector3::new(i as f64, (i % 3) as f64, 0.5)))
            .collect();
        let e = check_geometry(&plane, 11, true).unwrap_err().to_string();
        assert!(e.contains("plane"), "{e}");
        assert!(check_geometry(&plane, 6, false).is_ok());
    }
}
