//! The truth arm's errors that no method models (study variant `unmodelled`): the pitch
//! joints' axes tilted out of the arm plane, a lateral offset of the elbow, and a periodic
//! gear error on every joint. (Gravity sag, the fourth, is the simulated arm's
//! [`crate::sim_arm::GravitySag`].) Its own forward kinematics (rotations composed link by
//! link), not `hips::kinematics`, so the truth stays independent of the code under test.
//!
//! Seeding: the magnitudes are fixed, the signs and the gear phases are drawn from the study
//! seed (`ChaCha8Rng::seed_from_u64(seed ^ 0x0bad_f00d)`), so every seed is a different arm.

use nalgebra::{Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Tilt of each pitch axis about its link's x axis (rad): 0.3°.
pub const AXIS_TILT_RAD: f64 = 0.3 * std::f64::consts::PI / 180.0;
/// Lateral (y) offset of the elbow joint from the arm plane (m): 3 mm.
pub const LATERAL_OFFSET_M: f64 = 0.003;
/// Amplitude of the periodic gear error on every joint (rad): 0.05°.
pub const GEAR_AMPLITUDE_RAD: f64 = 0.05 * std::f64::consts::PI / 180.0;
/// Cycles of the gear error per radian of joint travel (a 6-tooth-per-turn ripple ≈ 1 / rad).
pub const GEAR_CYCLES_PER_RAD: f64 = 1.0;
/// Gravity sag at horizontal of the shoulder, elbow and wrist (rad), for the simulated arm.
pub const SAG_RAD: [f64; 3] = [
    0.08 * std::f64::consts::PI / 180.0,
    0.05 * std::f64::consts::PI / 180.0,
    0.02 * std::f64::consts::PI / 180.0,
];

/// The unmodelled errors of one truth arm.
#[derive(Debug, Clone, PartialEq)]
pub struct Unmodelled {
    /// Tilt of the shoulder, elbow and wrist axes about their link's x axis (rad).
    pub axis_tilt_rad: [f64; 3],
    /// Lateral offset of the elbow from the arm plane, along the link frame's y (m).
    pub lateral_offset_m: f64,
    /// Gear error amplitude (rad) and phase (rad) per joint: Δq = a·sin(k·q + φ).
    pub gear: [(f64, f64); 4],
}

impl Unmodelled {
    /// The errors of the study's `unmodelled` variant for `seed` (see the module docs).
    pub fn for_seed(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0bad_f00d);
        let mut sign = || if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
        let axis_tilt_rad = [
            sign() * AXIS_TILT_RAD,
            sign() * AXIS_TILT_RAD,
            sign() * AXIS_TILT_RAD,
        ];
        let lateral_offset_m = sign() * LATERAL_OFFSET_M;
        let mut gear = [(0.0, 0.0); 4];
        for g in gear.iter_mut() {
            *g = (
                GEAR_AMPLITUDE_RAD,
                rng.gen_range(0.0..std::f64::consts::TAU),
            );
        }
        Self {
            axis_tilt_rad,
            lateral_offset_m,
            gear,
        }
    }

    /// Tool point (m, base frame) of the paper arm with lengths `l` at joints `q` (rad).
    pub fn fk(&self, l: [f64; 3], q: [f64; 4]) -> Vector3<f64> {
        let q: Vec<f64> = q
            .iter()
            .zip(&self.gear)
            .map(|(qi, (a, phi))| qi + a * (GEAR_CYCLES_PER_RAD * qi + phi).sin())
            .collect();
        // A pitch axis: −y (a positive angle points the link down, +z), tilted about x.
        let pitch = |tilt: f64| {
            Unit::new_normalize(
                Rotation3::from_axis_angle(&Vector3::x_axis(), tilt) * -Vector3::y(),
            )
        };
        let mut rot = Rotation3::from_axis_angle(&Vector3::z_axis(), q[0]);
        let mut p = Vector3::zeros();
        let offsets = [
            Vector3::new(l[0], self.lateral_offset_m, 0.0),
            Vector3::new(l[1], 0.0, 0.0),
            Vector3::new(l[2], 0.0, 0.0),
        ];
        for k in 0..3 {
            rot *= Rotation3::from_axis_angle(&pitch(self.axis_tilt_rad[k]), q[k + 1]);
            p += rot * offsets[k];
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_errors_of_the_size_documented() {
        let l = [0.36, 0.306, 0.105];
        let none = Unmodelled {
            axis_tilt_rad: [0.0; 3],
            lateral_offset_m: 0.0,
            gear: [(0.0, 0.0); 4],
        };
        let arm = crate::paper_arm::PaperArm::new(l).unwrap();
        let u = Unmodelled::for_seed(1);
        assert_ne!(u, Unmodelled::for_seed(2));
        for q in [[0.1, 0.3, 0.9, 0.2], [-0.4, 0.1, 1.4, -0.3], [0.0; 4]] {
            // Without errors it is the closed form.
            let exact = arm.fk(&q).unwrap();
            assert!((none.fk(l, q) - exact).norm() < 1e-14);
            // With them, a few mm at most (3 mm offset, 0.3° tilts, 0.05° gear error).
            let d = (u.fk(l, q) - exact).norm();
            assert!(d > 1e-4 && d < 0.006, "{q:?}: {d} m");
        }
    }
}
