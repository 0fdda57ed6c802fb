//! The targets `hips demo` places the tool on, on a mock rig: for the paper arm the paper's
//! 60-point grid, for a chain arm (the SO-101, a URDF) a grid over the rig's work volume
//! (`[hips] work_volume_min_mm/max_mm`, or the `[safety]` box shrunk by a quarter on every
//! side). A target is usable when the nominal arm reaches it and its approach start at the
//! approach pitch, the truth arm reaches it at that pitch, and both truth cameras see it — for
//! a chain arm also the tag, facing them, at the truth pose.

use anyhow::{bail, Context, Result};
use hips::chain_kinematics::ChainKinematics;
use hips::kinematics::{IkOptions, OrientationConstraint};
use hips::planner::Kinematics;
use hips_study::paper_target_grid;
use mock_hw::oracle::inside_image;
use mock_hw::render::RayModel;
use nalgebra::{Vector2, Vector3};

use super::hardware::{MockTruth, TruthArm};
use crate::rig::Rig;

/// Cells per axis of a chain arm's target grid (x, y, z): 4 × 4 × 3 = 48 candidates.
const GRID_CELLS: [usize; 3] = [4, 4, 3];

/// Margin of a target's (and the tag's) projection inside both images (px).
const IMAGE_MARGIN_PX: f64 = 20.0;

/// Largest angle between the tag's face normal and the direction to a camera (deg), as the
/// preplan's visibility rule.
const MAX_FACING_DEG: f64 = 55.0;

/// The demo's candidate targets (m, world) and how they are named in reports.
pub struct DemoTargets {
    /// Candidates, in index order.
    pub candidates: Vec<Vector3<f64>>,
    /// What an index means (`grid target` / `work-volume target`).
    pub kind: &'static str,
}

/// The work volume of a chain arm (min, max corners, m).
pub fn work_volume_m(rig: &Rig) -> (Vector3<f64>, Vector3<f64>) {
    let mm = |v: [f64; 3]| Vector3::from(v) / 1000.0;
    match (rig.hips.work_volume_min_mm, rig.hips.work_volume_max_mm) {
        (Some(lo), Some(hi)) => (mm(lo), mm(hi)),
        _ => {
            let lo = mm(rig.safety.workspace_min_mm);
            let hi = mm(rig.safety.workspace_max_mm);
            let quarter = (hi - lo) / 4.0;
            (lo + quarter, hi - quarter)
        }
    }
}

/// The candidates of a rig: the paper grid for the paper arm, the work-volume grid otherwise
/// (index `cx·(ny·nz) + cy·nz + cz`, cell centres).
pub fn demo_targets(rig: &Rig) -> DemoTargets {
    if is_paper_arm(rig) {
        return DemoTargets {
            candidates: paper_target_grid(),
            kind: "grid target",
        };
    }
    let (lo, hi) = work_volume_m(rig);
    let [nx, ny, nz] = GRID_CELLS;
    let at = |k: usize, n: usize, a: usize| lo[a] + (hi[a] - lo[a]) * (k as f64 + 0.5) / n as f64;
    let mut candidates = Vec::with_capacity(nx * ny * nz);
    for ix in 0..nx {
        for iy in 0..ny {
            for iz in 0..nz {
                candidates.push(Vector3::new(at(ix, nx, 0), at(iy, ny, 1), at(iz, nz, 2)));
            }
        }
    }
    DemoTargets {
        candidates,
        kind: "work-volume target",
    }
}

/// Whether the rig's arm is the paper's (`arm.kinematics = "paper-arm"`).
pub fn is_paper_arm(rig: &Rig) -> bool {
    rig.arm.kinematics.trim() == "paper-arm"
}

/// The pose a run on a mock rig starts from and (a chain arm) goes through between placements
/// (rad): the paper arm's folded start, else `[mock] start_deg` (zeros when it does not fit).
pub fn start_pose_rad(rig: &Rig, dof: usize) -> Vec<f64> {
    if is_paper_arm(rig) {
        vec![0.0, -0.3, 1.2, 0.3]
    } else if rig.mock.start_deg.len() == dof {
        rig.mock.start_deg.iter().map(|d| d.to_radians()).collect()
    } else {
        vec![0.0; dof]
    }
}

/// A target (m, world) and its cue: the pixels, left and right, a person clicking it in both
/// images gives (the truth projection).
pub type CuedTarget = (Vector3<f64>, [Vector2<f64>; 2]);

/// Which targets a run places the tool on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TargetChoice {
    /// These candidate indices, each of which must be usable.
    Indices(Vec<usize>),
    /// This many, spread over the usable candidates ([`choose`]).
    Count(usize),
}

/// The chosen targets of a mock rig: candidate indices and, per target, its position (m,
/// world) and its cue — the truth projection in both images, what a person clicking it would
/// give. `start` is the arm's start pose (rad, [`start_pose_rad`]).
pub fn chosen_targets(
    rig: &Rig,
    kinematics: &ChainKinematics,
    truth: &MockTruth,
    start: &[f64],
    choice: &TargetChoice,
) -> Result<(Vec<usize>, Vec<CuedTarget>)> {
    let DemoTargets {
        candidates: grid,
        kind,
    } = demo_targets(rig);
    let normal = Vector3::from(rig.fiducial.normal);
    let standoff_m = rig.hips.approach_distance_mm / 1000.0;
    let ok = |i: usize| {
        grid.get(i)
            .is_some_and(|t| usable(t, kinematics, truth, start, standoff_m, normal))
    };
    let indices = match choice {
        TargetChoice::Count(n) => choose(grid.len(), *n, ok)?,
        TargetChoice::Indices(v) => {
            if let Some(i) = v.iter().find(|i| !ok(**i)) {
                bail!(
                    "{kind} {i} is not in 0..{}, out of reach or not seen by both cameras",
                    grid.len()
                );
            }
            v.clone()
        }
    };
    let mut targets = Vec::with_capacity(indices.len());
    for &i in &indices {
        let target = grid[i];
        let cue = match (
            truth.cameras[0].pixel(&target),
            truth.cameras[1].pixel(&target),
        ) {
            (Some(l), Some(r)) => [l, r],
            _ => bail!("{kind} {i} does not project into both cameras"),
        };
        targets.push((target, cue));
    }
    Ok((indices, targets))
}

/// The approach pitch of the nominal IK (rad), if it has one.
pub fn approach_pitch_rad(kinematics: &ChainKinematics) -> Option<f64> {
    match kinematics.ik.orientation {
        Some(OrientationConstraint::ToolPitch(p)) => Some(p),
        _ => None,
    }
}

/// Whether target `t` (m, world) is usable (module docs). `seed` is the arm's start (rad).
pub fn usable(
    t: &Vector3<f64>,
    kinematics: &ChainKinematics,
    truth: &MockTruth,
    seed: &[f64],
    approach_distance_m: f64,
    fiducial_normal: Vector3<f64>,
) -> bool {
    let seen = |p: &Vector3<f64>| {
        truth.cameras.iter().all(|c| {
            c.pixel(p)
                .is_some_and(|q| inside_image(&q, c.image_size(), IMAGE_MARGIN_PX))
        })
    };
    match &truth.arm {
        TruthArm::Paper(a) => {
            // As the demo has always chosen paper targets (no margin, no standoff check).
            let pitch = approach_pitch_rad(kinematics).unwrap_or(std::f64::consts::FRAC_PI_4);
            kinematics.inverse(t, None, seed).is_ok()
                && a.ik(t, pitch, true).is_ok()
                && truth.cameras.iter().all(|c| {
                    c.pixel(t)
                        .is_some_and(|q| inside_image(&q, c.image_size(), 0.0))
                })
        }
        TruthArm::Chain(c) => {
            let Ok(q) = kinematics.inverse(t, None, seed) else {
                return false;
            };
            let start = t - kinematics.chain.down().into_inner() * approach_distance_m;
            if kinematics.inverse(&start, None, &q).is_err() {
                return false;
            }
            let opts = IkOptions {
                orientation: kinematics.ik.orientation,
                ..IkOptions::default()
            };
            let Ok(qt) = c.ik(t, &q, &opts) else {
                return false;
            };
            let Ok(pose) = c.world_from_flange(&qt) else {
                return false;
            };
            let tag = pose.transform_point(&truth.fiducial_offset_m.into()).coords;
            let face = pose.rotation * fiducial_normal.normalize();
            let min_cos = MAX_FACING_DEG.to_radians().cos();
            seen(t)
                && seen(&tag)
                && truth
                    .cameras
                    .iter()
                    .all(|cam| face.dot(&(cam.c - tag).normalize()) >= min_cos)
        }
    }
}

/// `n` usable targets (indices into `targets.candidates`): with `n = 1` the first usable one
/// from the middle of the list on (what the demo has always chosen), otherwise `n` spread
/// evenly over all usable ones, in index order.
pub fn choose(candidates: usize, n: usize, usable: impl Fn(usize) -> bool) -> Result<Vec<usize>> {
    if n == 0 {
        bail!("--targets 0: at least one target");
    }
    if n == 1 {
        let i = (0..candidates)
            .map(|k| (candidates / 2 + k) % candidates)
            .find(|i| usable(*i))
            .context("no target is reachable and visible")?;
        return Ok(vec![i]);
    }
    let all: Vec<usize> = (0..candidates).filter(|i| usable(*i)).collect();
    if all.len() < n {
        bail!(
            "--targets {n}: only {} of the {candidates} candidates are reachable by both arms at \
             the approach pitch and seen by both cameras",
            all.len()
        );
    }
    Ok((0..n).map(|k| all[k * all.len() / n]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_target_is_the_first_usable_from_the_middle_and_more_are_spread() {
        let ok = |i: usize| !i.is_multiple_of(3);
        assert_eq!(choose(10, 1, ok).unwrap(), vec![5]);
        assert_eq!(choose(10, 1, |i| i == 2).unwrap(), vec![2]);
        // Usable: 1 2 4 5 7 8; three of them spread evenly.
        assert_eq!(choose(10, 3, ok).unwrap(), vec![1, 4, 7]);
        assert!(choose(10, 7, ok).is_err());
        assert!(choose(10, 0, ok).is_err());
    }
}
