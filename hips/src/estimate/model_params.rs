//! [`ParamModel`] for the camera's minimal parametrisation [`ModelParams`].

use nalgebra::{DMatrix, DVector, Vector2, Vector3};

use crate::camera::ModelParams;
use crate::error::Result;
use crate::estimate::problem::ParamModel;

impl ParamModel for ModelParams {
    fn param_count(&self) -> usize {
        self.len()
    }

    fn param_names(&self) -> Vec<String> {
        self.names()
    }

    fn param_values(&self) -> DVector<f64> {
        self.values()
    }

    fn set_param_values(&mut self, x: &DVector<f64>) -> Result<()> {
        self.set_values(x)
    }

    fn project_with_param_jacobian(
        &self,
        p: &Vector3<f64>,
    ) -> Result<(Vector2<f64>, DMatrix<f64>)> {
        self.project_with_jacobian(p)
    }

    fn write_param_jacobian(
        &self,
        p: &Vector3<f64>,
        scale: f64,
        jac: &mut DMatrix<f64>,
        row: usize,
    ) -> Result<Vector2<f64>> {
        self.project_with_jacobian_into(p, scale, jac, row)
    }

    fn project_points(&self, points: &[Vector3<f64>]) -> Vec<Result<Vector2<f64>>> {
        let m = self.model();
        points.iter().map(|p| m.project(p)).collect()
    }
}
