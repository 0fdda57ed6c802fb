//! CAHV, CAHVOR and CAHVORE camera models (JPL), per `../shared/spec/camera-models.md`.
//!
//! One type, [`CameraModel`], holds all three kinds in the JPL vector form. World length units
//! are whatever the model was made in (metres inside this project; JPL files are often cm):
//! C, E, points and ray origins share that unit. H and V are in pixels, A and O unit vectors,
//! R dimensionless. Pixels follow `docs/conventions.md`.
//!
//! * Projection (`project.rs`): [`CameraModel::project`], [`CameraModel::project_with_jacobian`]
//!   (∂q/∂P), [`CameraModel::project_with_param_jacobian`] (∂q/∂(C, A, H, V, O, R, E)). Points
//!   behind the camera, outside the CAHVORE field or past the distortion fold are errors.
//! * Unprojection (`unproject.rs`): [`CameraModel::unproject`] gives a [`Ray`] with origin
//!   (pixel-dependent for noncentral CAHVORE), unit direction and their exact pixel partials.
//! * Per model: `cahv.rs` (linear core), `cahvor.rs`, `cahvore.rs`; `radial.rs` (the radial
//!   polynomial, its fold and its inverse).
//! * `internal.rs` ([`Internal`]: hs, hc, vs, vc, θ), `pinhole.rs` ([`Pinhole`], exact with
//!   skew), `mrcal.rs` ([`MrcalModel`]), `gauge.rs` ([`CameraModel::without_r0`]),
//!   `params.rs` ([`ModelParams`]: the minimal parametrisation for least squares).

// Checks are written `!(x > 0.0)` on purpose: they must also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod baseline;
mod cahv;
mod cahvor;
mod cahvore;
pub mod cameramodel;
mod gauge;
pub mod internal;
pub mod mrcal;
pub mod params;
pub mod pinhole;
mod project;
mod radial;
pub mod ros;
mod square_centre;
pub mod unproject;

pub use baseline::{check_baseline, BaselineCheck};
pub use internal::Internal;
pub use mrcal::MrcalModel;
pub use params::{FitSet, ModelParams, ParamSpec};
pub use pinhole::Pinhole;
pub use unproject::Ray;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::{HipsError, Result};

/// Which member of the CAHV family a model is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ModelKind {
    /// Linear (pinhole) model: C, A, H, V. 12 numbers.
    Cahv,
    /// CAHV plus radial distortion about O with coefficients R (Gennery 2001). 18 numbers.
    Cahvor,
    /// CAHVOR plus entrance-pupil motion E and the base projection chosen by the linearity L
    /// (JPL types 1, 2, 3: L = 1, L = 0, general L). 21 numbers; L is fixed, not fitted.
    Cahvore {
        /// The linearity L (1 perspective, 0 equidistant fisheye, 0.5 stereographic, …).
        linearity: f64,
    },
}

/// A camera model in JPL vector form.
///
/// For [`ModelKind::Cahv`], `o` equals `a` and `r`, `e` are zero; for [`ModelKind::Cahvor`],
/// `e` is zero. `a` and `o` are unit vectors (normalised on construction).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraModel {
    /// Which model this is.
    pub kind: ModelKind,
    /// C: camera centre (entrance-pupil reference point), world units.
    pub c: Vector3<f64>,
    /// A: unit axis vector, pointing into the scene.
    pub a: Vector3<f64>,
    /// H: horizontal vector (px).
    pub h: Vector3<f64>,
    /// V: vertical vector (px).
    pub v: Vector3<f64>,
    /// O: unit symmetry axis of the radial distortion.
    pub o: Vector3<f64>,
    /// R = (r0, r1, r2): radial distortion coefficients.
    pub r: Vector3<f64>,
    /// E = (e0, e1, e2): entrance-pupil motion, world units (CAHVORE only).
    pub e: Vector3<f64>,
    /// Image size (columns, rows) in pixels, when known.
    pub image_size: Option<[u32; 2]>,
}

fn check_finite(what: &str, v: &Vector3<f64>) -> Result<()> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(HipsError::NotFinite {
                what: format!("{what}[{i}]"),
                value: *x,
            });
        }
    }
    Ok(())
}

fn unit(what: &str, v: &Vector3<f64>) -> Result<Vector3<f64>> {
    check_finite(what, v)?;
    let n = v.norm();
    if n < 1e-12 {
        return Err(HipsError::InvalidModel {
            reason: format!("{what} has zero length"),
        });
    }
    Ok(v / n)
}

impl CameraModel {
    /// A CAHV model. A is normalised.
    pub fn cahv(
        c: Vector3<f64>,
        a: Vector3<f64>,
        h: Vector3<f64>,
        v: Vector3<f64>,
    ) -> Result<Self> {
        let a = unit("A", &a)?;
        Self::new(
            ModelKind::Cahv,
            c,
            a,
            h,
            v,
            a,
            Vector3::zeros(),
            Vector3::zeros(),
        )
    }

    /// A CAHVOR model. A and O are normalised.
    pub fn cahvor(
        c: Vector3<f64>,
        a: Vector3<f64>,
        h: Vector3<f64>,
        v: Vector3<f64>,
        o: Vector3<f64>,
        r: Vector3<f64>,
    ) -> Result<Self> {
        Self::new(ModelKind::Cahvor, c, a, h, v, o, r, Vector3::zeros())
    }

    /// A CAHVORE model with linearity L. A and O are normalised.
    #[allow(clippy::too_many_arguments)]
    pub fn cahvore(
        c: Vector3<f64>,
        a: Vector3<f64>,
        h: Vector3<f64>,
        v: Vector3<f64>,
        o: Vector3<f64>,
        r: Vector3<f64>,
        e: Vector3<f64>,
        linearity: f64,
    ) -> Result<Self> {
        if !linearity.is_finite() {
            return Err(HipsError::NotFinite {
                what: "linearity L".into(),
                value: linearity,
            });
        }
        Self::new(ModelKind::Cahvore { linearity }, c, a, h, v, o, r, e)
    }

    #[allow(clippy::too_many_arguments)]
    fn new(
        kind: ModelKind,
        c: Vector3<f64>,
        a: Vector3<f64>,
        h: Vector3<f64>,
        v: Vector3<f64>,
        o: Vector3<f64>,
        r: Vector3<f64>,
        e: Vector3<f64>,
    ) -> Result<Self> {
        check_finite("C", &c)?;
        check_finite("H", &h)?;
        check_finite("V", &v)?;
        check_finite("R", &r)?;
        check_finite("E", &e)?;
        let a = unit("A", &a)?;
        let o = unit("O", &o)?;
        Ok(Self {
            kind,
            c,
            a,
            h,
            v,
            o,
            r,
            e,
            image_size: None,
        })
    }

    /// The same model with a known image size (columns, rows).
    pub fn with_image_size(mut self, width: u32, height: u32) -> Self {
        self.image_size = Some([width, height]);
        self
    }

    /// Number of JPL vector parameters: 12, 18 or 21 (order C, A, H, V, O, R, E).
    pub fn jpl_param_count(&self) -> usize {
        match self.kind {
            ModelKind::Cahv => 12,
            ModelKind::Cahvor => 18,
            ModelKind::Cahvore { .. } => 21,
        }
    }
}

pub mod file;
pub mod triangulate;
mod world_scale;

pub use file::ModelFile;
