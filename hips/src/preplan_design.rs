//! A preplan chosen for what the work needs: of the reachable, visible candidate poses, the
//! set whose bundle fit ([`crate::estimate::bundle_fit`]) predicts the smallest placement error
//! over a declared work volume (an I-optimal design, greedy).
//!
//! Linearised at the nominal chain and camera models, with iid pixel noise σ on every
//! coordinate: a set S of poses gives the bundle's parameter covariance σ² M_S⁻¹, M_S = Σ_{i∈S}
//! J_iᵀ J_i (J_i the 4 rows of pose i's two pixels, the bundle's columns: both cameras'
//! parameters, then the identifiable kinematic corrections). A tool placed at a work point P
//! with joints q_P errs by a_P δθ, a_P = [G_P, −H_P]
//! ([`crate::uncertainty::predict_placement_uncertainty`]): G_P the triangulation's response
//! to the cameras' parameters, H_P = ∂FK/∂θk at q_P. The design minimises the mean placement
//! variance over the work points, σ² tr(A M_S⁻¹) / n with A = Σ_P a_Pᵀ a_P. Poses are added one
//! at a time, each the candidate that lowers the criterion most (a rank-4 update of M_S⁻¹ by
//! the Woodbury identity), from a ridge M₀ = ε diag(M_all)/N that stands for almost no data.
//! The design looks at the work volume only, never at a target.

use std::str::FromStr;

use nalgebra::{DMatrix, DVector, Matrix4, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::{CameraModel, ModelParams};
use crate::error::{HipsError, Result};
use crate::estimate::bundle::start_jacobian;
use crate::estimate::{BundleOptions, Observation};
use crate::kinematics::Chain;
use crate::planner::Kinematics;
use crate::uncertainty::triangulation_sensitivity_of;

/// How a preplan's poses are chosen from the reachable, visible candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PreplanSelection {
    /// For the least predicted placement error over the declared work volume
    /// ([`design_preplan`]).
    Designed,
    /// Spread farthest apart in both images and the joint space
    /// ([`crate::preplan::generate_preplan`]).
    Spread,
}

impl FromStr for PreplanSelection {
    type Err = HipsError;

    /// `designed` or `spread`.
    fn from_str(s: &str) -> Result<Self> {
        match s.trim() {
            "designed" => Ok(Self::Designed),
            "spread" => Ok(Self::Spread),
            other => Err(HipsError::InvalidSetting {
                what: "preplan selection".into(),
                reason: format!("{other:?}: give designed or spread"),
            }),
        }
    }
}

/// A point of the declared work volume and the joints that put the tool there (world m, rad).
#[derive(Debug, Clone, PartialEq)]
pub struct WorkPoint {
    /// The point (world frame, m).
    pub point_m: Vector3<f64>,
    /// The joints of the rig's IK solution for it (rad).
    pub joints_rad: Vec<f64>,
}

/// `per_axis` points along each axis of the box `lo`–`hi` (world m), edges included (one point:
/// the middle), x fastest.
pub fn box_grid(lo: &Vector3<f64>, hi: &Vector3<f64>, per_axis: [usize; 3]) -> Vec<Vector3<f64>> {
    let at = |axis: usize, k: usize| {
        let n = per_axis[axis];
        if n <= 1 {
            0.5 * (lo[axis] + hi[axis])
        } else {
            lo[axis] + (hi[axis] - lo[axis]) * k as f64 / (n - 1) as f64
        }
    };
    let mut points = Vec::with_capacity(per_axis.iter().product());
    for k in 0..per_axis[2] {
        for j in 0..per_axis[1] {
            for i in 0..per_axis[0] {
                points.push(Vector3::new(at(0, i), at(1, j), at(2, k)));
            }
        }
    }
    points
}

/// The `points` (world m) the nominal `kinematics` reaches, each with its IK solution from
/// `seed` (rad): the work points of a design. Unreachable points are left out.
pub fn reachable_work_points<K: Kinematics + ?Sized>(
    kinematics: &K,
    points: &[Vector3<f64>],
    seed: &[f64],
) -> Vec<WorkPoint> {
    points
        .iter()
        .filter_map(|p| {
            kinematics.inverse(p, None, seed).ok().map(|q| WorkPoint {
                point_m: *p,
                joints_rad: q,
            })
        })
        .collect()
}

/// At most this many candidates enter a design; more are thinned evenly (every k-th in the
/// given order, Halton order keeping them spread). The design's cost grows with their number.
pub const MAX_DESIGN_CANDIDATES: usize = 2000;

/// The ridge's share of the mean candidate's information (dimensionless).
const RIDGE: f64 = 1e-3;

/// a_P (3 × parameters): the placement error at `work` for a parameter error, the
/// triangulation's response to the cameras' parameters less the corrected chain's at the work
/// point's joints ([`crate::uncertainty::predict_placement_uncertainty`]).
fn placement_rows(
    chain: &Chain,
    cams: &[ModelParams; 2],
    kin_idx: &[usize],
    work: &WorkPoint,
) -> Result<DMatrix<f64>> {
    let (_, g) = triangulation_sensitivity_of(&work.point_m, [&cams[0], &cams[1]])?;
    let nc = g.ncols();
    let (_, h) = chain.fk_param_jacobian(&work.joints_rad)?;
    let mut a = DMatrix::zeros(3, nc + kin_idx.len());
    a.columns_mut(0, nc).copy_from(&g);
    for (c, &i) in kin_idx.iter().enumerate() {
        for r in 0..3 {
            a[(r, nc + c)] = -h[(r, i)];
        }
    }
    Ok(a)
}

/// A designed preplan: the chosen candidates and what the design predicts for them.
#[derive(Debug, Clone, PartialEq)]
pub struct PreplanDesign {
    /// Indices into the candidates, in the order chosen.
    pub chosen: Vec<usize>,
    /// The predicted RMS placement error over the work points after the bundle fit of the
    /// chosen poses' observations, per pixel of detection noise σ (mm/px; linearised, no
    /// transition samples).
    pub placement_rms_mm_per_px: f64,
}

/// The linearised design problem: every candidate's rows and the work volume's A.
struct Design {
    /// The candidates' rows, 4 per candidate (4N × n).
    rows: DMatrix<f64>,
    /// A = Σ_P a_Pᵀ a_P (n × n).
    a: DMatrix<f64>,
    /// Number of work points.
    work: usize,
    /// The ridge M₀'s diagonal (n).
    ridge: DVector<f64>,
}

impl Design {
    fn new(
        chain: &Chain,
        models: [&CameraModel; 2],
        options: &BundleOptions,
        candidates: &[Vec<f64>],
        work: &[WorkPoint],
    ) -> Result<Self> {
        // Noise-free observations of every candidate, for the bundle's rank selection.
        let observations = candidates
            .iter()
            .map(|q| {
                let p = chain.fiducial_position(q)?;
                Ok(Observation {
                    joints: q.clone(),
                    pixels: [Some(models[0].project(&p)?), Some(models[1].project(&p)?)],
                    misses: [None, None],
                    corners: [None, None],
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let centres = BundleOptions {
            tag_corners: false,
            ..options.clone()
        };
        // The bundle's own rows: 4 per candidate (left u, v, right u, v), in order.
        let (rows, kin_idx) = start_jacobian(chain, &observations, models, &centres)?;
        let cams = [
            ModelParams::new(models[0], options.spec)?,
            ModelParams::new(models[1], options.spec)?,
        ];
        let n = rows.ncols();
        let mut a = DMatrix::<f64>::zeros(n, n);
        for w in work {
            let ap = placement_rows(chain, &cams, &kin_idx, w)?;
            a += ap.transpose() * ap;
        }
        let ridge = DVector::from_fn(n, |c, _| {
            RIDGE * rows.column(c).norm_squared() / candidates.len() as f64
        });
        if ridge.iter().any(|d| *d <= 0.0 || !d.is_finite()) {
            return Err(HipsError::DegenerateData {
                reason: "preplan design: a camera parameter or correction no candidate moves"
                    .into(),
            });
        }
        Ok(Self {
            rows,
            a,
            work: work.len(),
            ridge,
        })
    }

    fn candidate(&self, i: usize) -> nalgebra::DMatrixView<'_, f64> {
        self.rows.rows(4 * i, 4)
    }

    /// (M₀ + Σ_{i∈set} J_iᵀJ_i)⁻¹.
    fn covariance(&self, set: &[usize]) -> Result<DMatrix<f64>> {
        self.covariance_with(set, true)
    }

    /// (Σ_{i∈set} J_iᵀJ_i)⁻¹, with the ridge M₀ added when `ridge`.
    fn covariance_with(&self, set: &[usize], ridge: bool) -> Result<DMatrix<f64>> {
        let mut m = if ridge {
            DMatrix::from_diagonal(&self.ridge)
        } else {
            DMatrix::zeros(self.ridge.len(), self.ridge.len())
        };
        for &i in set {
            let j = self.candidate(i);
            m += j.transpose() * j;
        }
        m.try_inverse().ok_or_else(|| HipsError::DegenerateData {
            reason: "preplan design: singular information matrix".into(),
        })
    }

    /// tr(A Σ): the summed placement variance over the work points per px² (m²/px²).
    fn criterion(&self, sigma: &DMatrix<f64>) -> f64 {
        self.a.component_mul(sigma).sum()
    }

    /// The predicted RMS placement error over the work points of the bundle fit of `set`, per
    /// pixel of noise (mm/px), without the ridge.
    fn placement_rms_mm_per_px(&self, set: &[usize]) -> Result<f64> {
        let sigma = self.covariance_with(set, false)?;
        Ok((self.criterion(&sigma) / self.work as f64).sqrt() * 1e3)
    }

    /// The candidate outside `chosen` whose addition to Σ lowers tr(A Σ) most, and by how
    /// much; `None` when every candidate is chosen.
    fn best_addition(&self, sigma: &DMatrix<f64>, chosen: &[usize]) -> Option<(usize, f64)> {
        let gains = self.gains(sigma);
        (0..gains.len())
            .filter(|i| !chosen.contains(i))
            .max_by(|a, b| gains[*a].total_cmp(&gains[*b]))
            .map(|i| (i, gains[i]))
    }

    /// For every candidate, how much adding it lowers tr(A Σ):
    /// tr((I + J Σ Jᵀ)⁻¹ J Σ A Σ Jᵀ) (Woodbury).
    fn gains(&self, sigma: &DMatrix<f64>) -> Vec<f64> {
        let u = &self.rows * sigma;
        let v = &self.rows * (sigma * &self.a * sigma);
        (0..self.rows.nrows() / 4)
            .map(|i| {
                let j = self.candidate(i);
                let s = Matrix4::identity() + fixed4(&(u.rows(4 * i, 4) * j.transpose()));
                let t = fixed4(&(v.rows(4 * i, 4) * j.transpose()));
                s.try_inverse()
                    .map_or(f64::NEG_INFINITY, |si| (si * t).trace())
            })
            .collect()
    }
}

/// Choose `poses` of the `candidates` (joints, rad; each visible in both nominal images) for
/// the smallest predicted mean placement variance over `work` (module docs): greedily, then
/// exchanging a chosen pose for a better candidate while that helps (at most `EXCHANGES`
/// passes). Of more than [`MAX_DESIGN_CANDIDATES`] candidates every k-th is considered.
/// Errors: fewer candidates than poses, no work point, a candidate the nominal models cannot
/// project, parameters no candidate determines.
pub fn design_preplan(
    chain: &Chain,
    models: [&CameraModel; 2],
    options: &BundleOptions,
    candidates: &[Vec<f64>],
    work: &[WorkPoint],
    poses: usize,
) -> Result<PreplanDesign> {
    if candidates.len() < poses || work.is_empty() || poses == 0 {
        return Err(HipsError::DegenerateData {
            reason: format!(
                "preplan design: {} candidates for {poses} poses, {} work points",
                candidates.len(),
                work.len()
            ),
        });
    }
    let stride = candidates.len().div_ceil(MAX_DESIGN_CANDIDATES).max(1);
    let considered: Vec<usize> = (0..candidates.len()).step_by(stride).collect();
    let thinned: Vec<Vec<f64>> = considered.iter().map(|&i| candidates[i].clone()).collect();
    if thinned.len() < poses {
        return Err(HipsError::DegenerateData {
            reason: format!(
                "preplan design: {} of {} candidates considered for {poses} poses",
                thinned.len(),
                candidates.len()
            ),
        });
    }
    let design = Design::new(chain, models, options, &thinned, work)?;
    let mut chosen: Vec<usize> = Vec::with_capacity(poses);
    let mut sigma = design.covariance(&chosen)?;
    while chosen.len() < poses {
        let Some((best, _)) = design.best_addition(&sigma, &chosen) else {
            break;
        };
        chosen.push(best);
        sigma = design.covariance(&chosen)?;
    }
    for _ in 0..EXCHANGES {
        let mut improved = false;
        for k in 0..chosen.len() {
            let current = design.criterion(&sigma);
            let mut rest = chosen.clone();
            rest.remove(k);
            let without = design.covariance(&rest)?;
            let Some((best, gain)) = design.best_addition(&without, &chosen) else {
                continue;
            };
            if design.criterion(&without) - gain < current * (1.0 - 1e-6) {
                chosen[k] = best;
                sigma = design.covariance(&chosen)?;
                improved = true;
            }
        }
        if !improved {
            break;
        }
    }
    Ok(PreplanDesign {
        placement_rms_mm_per_px: design.placement_rms_mm_per_px(&chosen)?,
        chosen: chosen.into_iter().map(|k| considered[k]).collect(),
    })
}

/// What [`design_preplan`] predicts for a preplan of `poses` (joints, rad) chosen otherwise:
/// the RMS placement error over `work` per pixel of noise (mm/px), the corrections those of
/// the bundle on `poses`.
pub fn predicted_placement_rms_mm_per_px(
    chain: &Chain,
    models: [&CameraModel; 2],
    options: &BundleOptions,
    poses: &[Vec<f64>],
    work: &[WorkPoint],
) -> Result<f64> {
    let design = Design::new(chain, models, options, poses, work)?;
    let all: Vec<usize> = (0..poses.len()).collect();
    design.placement_rms_mm_per_px(&all)
}

/// Exchange passes after the greedy choice.
const EXCHANGES: usize = 3;

fn fixed4(m: &DMatrix<f64>) -> Matrix4<f64> {
    Matrix4::from_fn(|r, c| m[(r, c)])
}

#[cfg(test)]
#[path = "preplan_design_tests.rs"]
mod tests;
