//! Projection of world points to pixels, with analytic Jacobians (spec §2.1, §3.1, §4.1, §7).

use nalgebra::{DMatrix, Matrix2x3, Matrix3, SMatrix, Vector2, Vector3};

use crate::error::{HipsError, Result};

use super::{cahv, cahvor, cahvore, CameraModel, ModelKind};

/// A distorted vector p′ (world axes, world units, relative to C) and its derivatives.
pub(crate) struct DistortionJacobian {
    /// p′.
    pub pp: Vector3<f64>,
    /// ∂p′/∂p, p = P − C.
    pub d_p: Matrix3<f64>,
    /// ∂p′/∂O (O as a free 3-vector, at |O| = 1).
    pub d_o: Matrix3<f64>,
    /// ∂p′/∂(r0, r1, r2).
    pub d_r: Matrix3<f64>,
    /// ∂p′/∂(e0, e1, e2).
    pub d_e: Matrix3<f64>,
}

/// The most JPL parameters of any model (CAHVORE: C, A, H, V, O, R, E).
pub(crate) const JPL_MAX: usize = 21;

fn check_point(p: &Vector3<f64>) -> Result<()> {
    for (i, x) in p.iter().enumerate() {
        if !x.is_finite() {
            return Err(HipsError::NotFinite {
                what: format!("projected point P[{i}]"),
                value: *x,
            });
        }
    }
    Ok(())
}

impl CameraModel {
    /// The distorted vector p′ of `p = P − C` (world units, world axes); for CAHV p′ = p.
    #[inline]
    fn distort(&self, p: &Vector3<f64>, point: &Vector3<f64>) -> Result<Vector3<f64>> {
        match self.kind {
            ModelKind::Cahv => Ok(*p),
            ModelKind::Cahvor => cahvor::distort(self, p, point),
            ModelKind::Cahvore { linearity } => cahvore::distort(self, linearity, p, point),
        }
    }

    fn distort_jac(&self, p: &Vector3<f64>, point: &Vector3<f64>) -> Result<DistortionJacobian> {
        match self.kind {
            ModelKind::Cahv => Ok(DistortionJacobian {
                pp: *p,
                d_p: Matrix3::identity(),
                d_o: Matrix3::zeros(),
                d_r: Matrix3::zeros(),
                d_e: Matrix3::zeros(),
            }),
            ModelKind::Cahvor => cahvor::distort_jac(self, p, point),
            ModelKind::Cahvore { linearity } => cahvore::distort_jac(self, linearity, p, point),
        }
    }

    /// Pixel (px, per `docs/conventions.md`) of the world point `p` (world units).
    ///
    /// Errors with [`HipsError::NoProjection`] when the point is behind the camera
    /// (`(P′−C)·A ≤ 0`, or behind the plane through C normal to O for CAHVOR), outside the
    /// CAHVORE field (`θ·|L| > π/2` or θ ≥ π), beyond the fold of the radial distortion
    /// (where the model stops being one-to-one), or when the CAHVORE angle solve fails.
    pub fn project(&self, p: &Vector3<f64>) -> Result<Vector2<f64>> {
        check_point(p)?;
        let pc = p - self.c;
        let pp = self.distort(&pc, p)?;
        cahv::project(self, &pp, p)
    }

    /// Pixel and ∂q/∂P (2×3, px per world unit). Same errors as [`CameraModel::project`].
    pub fn project_with_jacobian(
        &self,
        p: &Vector3<f64>,
    ) -> Result<(Vector2<f64>, Matrix2x3<f64>)> {
        check_point(p)?;
        let pc = p - self.c;
        let dj = self.distort_jac(&pc, p)?;
        let lj = cahv::project_jac(self, &dj.pp, p)?;
        Ok((lj.q, lj.d_pp * dj.d_p))
    }

    /// Pixel, ∂q/∂P (2×3) and ∂q/∂(JPL parameters) (2×12, 2×18 or 2×21; columns in the order
    /// C, A, H, V, O, R, E, three each). A and O are taken as free 3-vectors (the derivative
    /// at the stored unit vectors, without renormalisation). Same errors as
    /// [`CameraModel::project`].
    pub fn project_with_param_jacobian(
        &self,
        p: &Vector3<f64>,
    ) -> Result<(Vector2<f64>, Matrix2x3<f64>, DMatrix<f64>)> {
        let (q, dq_dp, jac) = self.project_with_jpl_jacobian(p)?;
        let n = self.jpl_param_count();
        Ok((q, dq_dp, DMatrix::from_fn(2, n, |r, c| jac[(r, c)])))
    }

    /// As [`CameraModel::project_with_param_jacobian`], without allocating: ∂q/∂(JPL) as a
    /// fixed 2×21 matrix whose columns past [`CameraModel::jpl_param_count`] are zero.
    pub(crate) fn project_with_jpl_jacobian(
        &self,
        p: &Vector3<f64>,
    ) -> Result<(Vector2<f64>, Matrix2x3<f64>, SMatrix<f64, 2, JPL_MAX>)> {
        check_point(p)?;
        let pc = p - self.c;
        let dj = self.distort_jac(&pc, p)?;
        let lj = cahv::project_jac(self, &dj.pp, p)?;
        let dq_dp = lj.d_pp * dj.d_p;
        let n = self.jpl_param_count();
        let mut jac = SMatrix::<f64, 2, JPL_MAX>::zeros();
        let w = lj.pp_over_range;
        for k in 0..3 {
            jac[(0, k)] = -dq_dp[(0, k)];
            jac[(1, k)] = -dq_dp[(1, k)];
            jac[(0, 3 + k)] = -lj.q.x * w[k];
            jac[(1, 3 + k)] = -lj.q.y * w[k];
            jac[(0, 6 + k)] = w[k];
            jac[(1, 9 + k)] = w[k];
        }
        if n > 12 {
            let dq_do = lj.d_pp * dj.d_o;
            let dq_dr = lj.d_pp * dj.d_r;
            jac.fixed_view_mut::<2, 3>(0, 12).copy_from(&dq_do);
            jac.fixed_view_mut::<2, 3>(0, 15).copy_from(&dq_dr);
        }
        if n > 18 {
            let dq_de = lj.d_pp * dj.d_e;
            jac.fixed_view_mut::<2, 3>(0, 18).copy_from(&dq_de);
        }
        Ok((lj.q, dq_dp, jac))
    }

    /// true for CAHVORE with E ≠ 0: then q depends on the range of a point as well as on its
    /// direction, and each pixel's ray has its own origin.
    pub fn is_noncentral(&self) -> bool {
        matches!(self.kind, ModelKind::Cahvore { .. }) && self.e != Vector3::zeros()
    }
}
