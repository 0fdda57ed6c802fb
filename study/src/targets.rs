//! The paper's 60 nominal target locations (`paper-study.md`, "Targets").

use hips::kinematics::{paper_arm_ik, PAPER_ARM_LENGTHS_M};
use hips::target::StereoPixel;
use hips::visibility::in_both_images;
use nalgebra::Vector3;

use crate::setup::StudySetup;

/// Grid x values (m, forward).
pub const GRID_X_M: [f64; 6] = [0.40, 0.46, 0.52, 0.58, 0.64, 0.70];
/// Grid y values (m, right).
pub const GRID_Y_M: [f64; 5] = [-0.20, -0.10, 0.0, 0.10, 0.20];
/// Grid z values (m, down).
pub const GRID_Z_M: [f64; 2] = [0.15, 0.30];

/// The 60 grid points in the base frame (m), indexed z first (fastest), then y, then x: index
/// `10·ix + 2·iy + iz`, so the first ten are the closest range, as in the paper's Fig. 5.
pub fn paper_target_grid() -> Vec<Vector3<f64>> {
    let mut out = Vec::with_capacity(60);
    for x in GRID_X_M {
        for y in GRID_Y_M {
            for z in GRID_Z_M {
                out.push(Vector3::new(x, y, z));
            }
        }
    }
    out
}

/// Whether the protocol keeps target `t` (m, world) as reachable: the closed-form IK of the
/// nominal arm (`hips::kinematics::paper_arm_ik`) and of the truth arm both solve it at the
/// study's tool pitch on the elbow-up branch, inside the simulated arm's joint limits.
pub fn reachable(setup: &StudySetup, t: &Vector3<f64>) -> bool {
    let within = |q: [f64; 4]| {
        q.iter()
            .zip(&setup.arm.limits_rad)
            .all(|(v, (lo, hi))| v >= lo && v <= hi)
    };
    let nominal = paper_arm_ik(PAPER_ARM_LENGTHS_M, t, setup.tool_pitch_rad, true);
    let truth = setup.truth_arm.ik(t, setup.tool_pitch_rad, true);
    matches!((nominal, truth), (Ok(a), Ok(b)) if within(a) && within(b))
}

/// The cue pixels of target `t` (m, world): its noise-free projection into both truth cameras,
/// `None` where it is outside either image (the protocol drops the target) or does not project.
pub fn truth_cues(setup: &StudySetup, t: &Vector3<f64>) -> Option<StereoPixel> {
    in_both_images(&setup.truth_cameras, t, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_order() {
        let g = paper_target_grid();
        assert_eq!(g.len(), 60);
        assert_eq!(g[0], Vector3::new(0.40, -0.20, 0.15));
        assert_eq!(g[1], Vector3::new(0.40, -0.20, 0.30));
        assert_eq!(g[2], Vector3::new(0.40, -0.10, 0.15));
        assert_eq!(g[10], Vector3::new(0.46, -0.20, 0.15));
        assert_eq!(g[59], Vector3::new(0.70, 0.20, 0.30));
    }
}
