//! Closed-form inverse kinematics of the paper-study arm (yaw + planar 3-link pitch arm) with a
//! given tool pitch.
//!
//! With the tool pitch `a4` fixed, the wrist (joint 4) is at `r_w = r − L3 cos a4`,
//! `h_w = h − L3 sin a4` in the arm's vertical plane, and the shoulder–elbow–wrist triangle
//! has the law-of-cosines solution `cos q3 = (r_w² + h_w² − L1² − L2²) / (2 L1 L2)`. Elbow up
//! (z down) is `q3 > 0`.

use std::f64::consts::PI;

use nalgebra::Vector3;

use crate::error::{HipsError, Result};

/// `angle` wrapped into (−π, π] (rad).
pub fn wrap_angle(angle: f64) -> f64 {
    let mut a = angle % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

/// Exact IK of the paper arm (`Chain::paper_arm_with_lengths(lengths_m)`): joint values
/// `[q1, q2, q3, q4]` (rad, each in (−π, π]) that put the tool point on `target_m` (world
/// frame: x forward, y right, z down; m) with tool pitch `a4 = q2 + q3 + q4 = tool_pitch_rad`
/// below horizontal, on the elbow-up (`q3 ≥ 0`) or elbow-down branch. The yaw faces the target
/// (`q1 = atan2(y, x)`; 0 on the yaw axis).
///
/// Errors: [`HipsError::Unreachable`] when the wrist point is beyond `L1 + L2` or inside
/// `|L1 − L2|` of the shoulder; `distance_m` is how far the wrist point (and so the tool point,
/// with the pitch and yaw held) is from the reachable annulus in the target's vertical plane.
pub fn paper_arm_ik(
    lengths_m: [f64; 3],
    target_m: &Vector3<f64>,
    tool_pitch_rad: f64,
    elbow_up: bool,
) -> Result<[f64; 4]> {
    for (i, v) in target_m.iter().enumerate() {
        if !v.is_finite() {
            return Err(HipsError::NotFinite {
                what: format!("IK target[{i}]"),
                value: *v,
            });
        }
    }
    if !tool_pitch_rad.is_finite() {
        return Err(HipsError::NotFinite {
            what: "IK tool pitch".into(),
            value: tool_pitch_rad,
        });
    }
    for (i, l) in lengths_m.iter().enumerate() {
        if !(l.is_finite() && *l > 0.0) {
            return Err(HipsError::InvalidChain {
                field: format!("paper arm L{}", i + 1),
                reason: format!("link length {l} m must be finite and positive"),
            });
        }
    }
    let [l1, l2, l3] = lengths_m;
    let r = target_m.x.hypot(target_m.y);
    let q1 = if r > 0.0 {
        target_m.y.atan2(target_m.x)
    } else {
        0.0
    };
    let rw = r - l3 * tool_pitch_rad.cos();
    let hw = target_m.z - l3 * tool_pitch_rad.sin();
    let d = rw.hypot(hw);
    let outer = l1 + l2;
    let inner = (l1 - l2).abs();
    let target = [target_m.x, target_m.y, target_m.z];
    if d > outer {
        return Err(HipsError::Unreachable {
            target_m: target,
            distance_m: d - outer,
            reason: format!(
                "beyond reach: wrist point {d:.4} m from the shoulder, L1 + L2 = {outer:.4} m"
            ),
        });
    }
    if d < inner {
        return Err(HipsError::Unreachable {
            target_m: target,
            distance_m: inner - d,
            reason: format!("inside the minimum reach: wrist point {d:.4} m from the shoulder, |L1 − L2| = {inner:.4} m"),
        });
    }
    let c3 = ((d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
    let q3 = if elbow_up { c3.acos() } else { -c3.acos() };
    let a2 = hw.atan2(rw) - (l2 * q3.sin()).atan2(l1 + l2 * q3.cos());
    let q2 = wrap_angle(a2);
    let q4 = wrap_angle(tool_pitch_rad - a2 - q3);
    Ok([q1, q2, q3, q4])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::PAPER_ARM_LENGTHS_M;
    use crate::kinematics::Chain;
    use std::f64::consts::FRAC_PI_4;

    #[test]
    fn solves_the_spec_grid_elbow_up() {
        let c = Chain::paper_arm();
        let mut reachable = 0;
        for z in [0.15, 0.30] {
            for y in [-0.20, -0.10, 0.0, 0.10, 0.20] {
                for x in [0.40, 0.46, 0.52, 0.58, 0.64, 0.70] {
                    let t = Vector3::new(x, y, z);
                    if let Ok(q) = paper_arm_ik(PAPER_ARM_LENGTHS_M, &t, FRAC_PI_4, true) {
                        reachable += 1;
                        assert!(q[2] > 0.0);
                        let p = c.tool_position(&q).unwrap();
                        assert!((p - t).norm() < 1e-12, "{t} -> {p}");
                        assert!((c.tool_pitch(&q).unwrap() - FRAC_PI_4).abs() < 1e-12);
                    }
                }
            }
        }
        // Most of the grid is reachable with a 45° pitch; the far corners are not.
        assert!(reachable > 40 && reachable < 60, "{reachable}");
    }

    #[test]
    fn elbow_down_is_the_mirror() {
        let c = Chain::paper_arm();
        let t = Vector3::new(0.5, 0.1, 0.2);
        let up = paper_arm_ik(PAPER_ARM_LENGTHS_M, &t, 0.3, true).unwrap();
        let down = paper_arm_ik(PAPER_ARM_LENGTHS_M, &t, 0.3, false).unwrap();
        assert!((up[2] + down[2]).abs() < 1e-12 && up[2] > 0.0);
        assert!((c.tool_position(&down).unwrap() - t).norm() < 1e-12);
    }

    #[test]
    fn unreachable_distance_is_exact() {
        // Horizontal tool, target straight ahead at 1.0 m: wrist at 0.9 m, reach 0.65 m.
        let e =
            paper_arm_ik(PAPER_ARM_LENGTHS_M, &Vector3::new(1.0, 0.0, 0.0), 0.0, true).unwrap_err();
        match e {
            HipsError::Unreachable { distance_m, .. } => assert!((distance_m - 0.25).abs() < 1e-12),
            other => panic!("{other}"),
        }
        // Too close: wrist point 0.02 m from the shoulder, inner radius 0.05 m.
        let e = paper_arm_ik(
            PAPER_ARM_LENGTHS_M,
            &Vector3::new(0.12, 0.0, 0.0),
            0.0,
            true,
        )
        .unwrap_err();
        match e {
            HipsError::Unreachable { distance_m, .. } => assert!((distance_m - 0.03).abs() < 1e-12),
            other => panic!("{other}"),
        }
    }

    #[test]
    fn wrap_angle_range() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-15);
    }
}
