//! Where and how often the backlash run stops: for each joint, the hold pose where its motion
//! shows most in both cameras, and the captures per stop that the predicted σ asks for.
//!
//! The prediction follows the estimator of [`crate::backlash`]: at a hold pose `q` the
//! fiducial's feature points (a tag's four corners when its size and face direction are known,
//! else its centre) are projected through the camera models, triangulated back with the pixel
//! noise σ_px into covariances `C_i`, and each moves by `d_i = z × (p_i − o)` per radian of the
//! joint. One capture of one stop carries the information `I = Σ d_iᵀ C_i⁻¹ d_i` (rad⁻²), a pair
//! of stops twice its variance, and the mean over `A` test angles with `n` captures per stop
//! has
//!
//! ```text
//! σ_b = √(2 / (I · n · A))
//! ```
//!
//! The hold pose is the candidate (e.g. the rig's preplan poses: reachable, safe, in view)
//! with the largest `I` whose every test stop keeps the fiducial in view; `n` is the smallest
//! count (within the caller's bounds) that brings σ_b to the target.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::triangulate::{triangulate, TriangulationMethod};
use crate::camera::CameraModel;
use crate::error::{HipsError, Result};
use crate::planner::Kinematics;

/// A flat tag on the flange, for predicting what its corners show.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TagGeometry {
    /// Side of the tag's black square (m).
    pub side_m: f64,
    /// The printed face's normal in the flange frame (unit).
    pub normal_flange: Vector3<f64>,
}

/// What the caller asks of the plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    /// Joints to test (chain indices), in order.
    pub joints: Vec<usize>,
    /// Test angles as offsets from each joint's hold angle (rad).
    pub offsets_rad: Vec<f64>,
    /// How far past each test angle the joint goes before coming back (rad, > 0).
    pub overshoot_rad: f64,
    /// σ of one detection (px) for the prediction.
    pub pixel_sigma_px: f64,
    /// The σ of each joint's backlash to aim for (deg).
    pub target_sigma_deg: f64,
    /// Fewest and most captures per stop.
    pub captures: (usize, usize),
    /// The tag, when its size and face direction are known; `None`: the centre only.
    pub tag: Option<TagGeometry>,
}

/// The test of one joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointTest {
    /// The joint (chain index).
    pub joint: usize,
    /// The pose every other joint holds, and the centre of this joint's test angles (rad).
    pub hold_rad: Vec<f64>,
    /// Captures averaged at each stop.
    pub captures: usize,
    /// Predicted 1σ of one capture's measured angle at one stop (deg); NaN when unknown.
    pub predicted_stop_sigma_deg: f64,
    /// Predicted 1σ of the joint's backlash (deg); NaN when unknown.
    pub predicted_sigma_deg: f64,
    /// Distance of the tool point from the joint's axis over the caller's working poses
    /// (m, their mean), for the backlash at the tool; `None` when not known.
    pub tool_lever_m: Option<f64>,
    /// Poses (rad) the arm passes through on its way to `hold_rad` from where the previous
    /// test left it (or from where it stood), because the straight move would leave the
    /// safety box ([`route_tests`]); empty: straight there.
    #[serde(default)]
    pub via_rad: Vec<Vec<f64>>,
}

/// The information (rad⁻²) one capture gives about joint `joint`'s angle at `q`, and the
/// fiducial centre's lever (m). An error when a point does not project or triangulate.
pub fn stop_information<K: Kinematics>(
    kinematics: &K,
    models: &[CameraModel; 2],
    q: &[f64],
    joint: usize,
    pixel_sigma_px: f64,
    tag: Option<&TagGeometry>,
) -> Result<(f64, f64)> {
    let centre = kinematics.fiducial_position(q)?;
    let mut points = vec![centre];
    let mut axis = None;
    if let Some(chain) = kinematics.chain() {
        let pose = chain.pose(q)?;
        if joint >= chain.dof() {
            return Err(joint_error(joint, chain.dof()));
        }
        axis = Some((pose.joint_origin(joint), pose.joint_axis(chain, joint)));
        if let Some(t) = tag {
            let n = t.normal_flange.normalize();
            let helper = if n.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let a = n.cross(&helper).normalize();
            let b = n.cross(&a);
            let rot = pose.world_from_flange.rotation;
            points = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .iter()
                .map(|&(sa, sb)| centre + rot * (0.5 * t.side_m * (sa * a + sb * b)))
                .collect();
        }
    }
    let velocities: Vec<Vector3<f64>> = match axis {
        Some((o, z)) => points.iter().map(|p| z.cross(&(p - o))).collect(),
        None => vec![centre_velocity(kinematics, q, joint)?],
    };
    let lever = match axis {
        Some((o, z)) => z.cross(&(centre - o)).norm(),
        None => velocities[0].norm(),
    };
    let mut info = 0.0;
    for (p, d) in points.iter().zip(&velocities) {
        let l = models[0].project(p)?;
        let r = models[1].project(p)?;
        let t = triangulate(
            &models[0],
            &models[1],
            &l,
            &r,
            pixel_sigma_px,
            TriangulationMethod::Optimal,
        )?;
        let w: Matrix3<f64> =
            t.covariance
                .try_inverse()
                .ok_or_else(|| HipsError::InvalidSetting {
                    what: format!("backlash prediction for joint {joint}"),
                    reason: "the triangulation covariance is singular".into(),
                })?;
        info += d.dot(&(w * d));
    }
    Ok((info, lever))
}

fn joint_error(joint: usize, dof: usize) -> HipsError {
    HipsError::InvalidSetting {
        what: "backlash plan joints".into(),
        reason: format!("joint {joint} does not exist (the arm has joints 0..{dof})"),
    }
}

/// The fiducial centre's velocity (m/rad) for joint `joint` at `q`, by central differences of
/// the nominal FK.
pub fn centre_velocity<K: Kinematics>(
    kinematics: &K,
    q: &[f64],
    joint: usize,
) -> Result<Vector3<f64>> {
    if joint >= q.len() {
        return Err(joint_error(joint, q.len()));
    }
    const H: f64 = 1e-6;
    let mut qq = q.to_vec();
    qq[joint] = q[joint] + H;
    let plus = kinematics.fiducial_position(&qq)?;
    qq[joint] = q[joint] - H;
    let minus = kinematics.fiducial_position(&qq)?;
    Ok((plus - minus) / (2.0 * H))
}

/// The mean distance (m) of the tool point from joint `joint`'s axis over `poses`, `None`
/// without a chain or poses.
pub fn tool_lever_m<K: Kinematics>(
    kinematics: &K,
    poses: &[Vec<f64>],
    joint: usize,
) -> Option<f64> {
    let chain = kinematics.chain()?;
    let levers: Vec<f64> = poses
        .iter()
        .filter_map(|q| {
            let pose = chain.pose(q).ok()?;
            let tool = pose.point(chain.tool());
            let (o, z) = (pose.joint_origin(joint), pose.joint_axis(chain, joint));
            Some(z.cross(&(tool - o)).norm())
        })
        .collect();
    (!levers.is_empty()).then(|| levers.iter().sum::<f64>() / levers.len() as f64)
}

/// Every goal of joint `j`'s test at hold angle `centre` (rad): each test angle and its two
/// overshoots.
fn test_angles(centre: f64, offsets: &[f64], overshoot: f64) -> Vec<f64> {
    offsets
        .iter()
        .flat_map(|o| [centre + o - overshoot, centre + o, centre + o + overshoot])
        .collect()
}

/// Plan the run: for each joint the candidate with the most information whose every test stop
/// passes `in_view`, and the captures for the target σ. `working_poses` give the tool's lever
/// (e.g. the rig's preplan). An error names a joint no candidate can test.
pub fn plan_backlash<K: Kinematics>(
    kinematics: &K,
    models: &[CameraModel; 2],
    candidates: &[Vec<f64>],
    working_poses: &[Vec<f64>],
    mut in_view: impl FnMut(&[f64]) -> bool,
    request: &PlanRequest,
) -> Result<Vec<JointTest>> {
    let bad = |what: &str, reason: String| HipsError::InvalidSetting {
        what: format!("backlash plan {what}"),
        reason,
    };
    if request.joints.is_empty() {
        return Err(bad("joints", "no joint to test".into()));
    }
    if request.offsets_rad.is_empty() {
        return Err(bad("angles", "no test angle".into()));
    }
    if candidates.is_empty() {
        return Err(bad("hold poses", "no candidate pose".into()));
    }
    let (min_n, max_n) = request.captures;
    if min_n == 0 || max_n < min_n {
        return Err(bad(
            "captures",
            format!("{min_n}..{max_n} must be at least 1 and ordered"),
        ));
    }
    if !(request.target_sigma_deg.is_finite() && request.target_sigma_deg > 0.0) {
        return Err(bad(
            "target σ",
            format!("{}° must be positive", request.target_sigma_deg),
        ));
    }
    if !(request.pixel_sigma_px.is_finite() && request.pixel_sigma_px > 0.0) {
        return Err(bad(
            "pixel σ",
            format!("{} px must be positive", request.pixel_sigma_px),
        ));
    }
    let dof = kinematics.dof();
    let a = request.offsets_rad.len() as f64;
    let target = request.target_sigma_deg.to_radians();
    let mut tests = Vec::new();
    for &j in &request.joints {
        if j >= dof {
            return Err(joint_error(j, dof));
        }
        let mut best: Option<(f64, &Vec<f64>)> = None;
        for q in candidates {
            if q.len() != dof {
                return Err(HipsError::JointCount {
                    what: "backlash hold pose".into(),
                    expected: dof,
                    got: q.len(),
                });
            }
            let all_in_view = test_angles(q[j], &request.offsets_rad, request.overshoot_rad)
                .into_iter()
                .all(|t| {
                    let mut s = q.clone();
                    s[j] = t;
                    in_view(&s)
                });
            if !all_in_view {
                continue;
            }
            let Ok((info, _)) = stop_information(
                kinematics,
                models,
                q,
                j,
                request.pixel_sigma_px,
                request.tag.as_ref(),
            ) else {
                continue;
            };
            let better = match best {
                Some((b, _)) => info > b,
                None => true,
            };
            if info.is_finite() && better {
                best = Some((info, q));
            }
        }
        let Some((info, hold)) = best else {
            return Err(HipsError::Backlash {
                joint: j,
                reason: format!(
                    "none of the {} candidate hold poses keeps the fiducial in view of both \
                     cameras over the joint's test angles (±{:.1}° with the overshoot): fewer \
                     or smaller test angles, or other poses",
                    candidates.len(),
                    (request
                        .offsets_rad
                        .iter()
                        .fold(0.0f64, |m, o| m.max(o.abs()))
                        + request.overshoot_rad)
                        .to_degrees()
                ),
            });
        };
        let want = (2.0 / (info * a * target * target)).ceil();
        let captures = if want.is_finite() {
            (want as usize).clamp(min_n, max_n)
        } else {
            max_n
        };
        tests.push(JointTest {
            joint: j,
            hold_rad: hold.clone(),
            captures,
            predicted_stop_sigma_deg: (1.0 / info.sqrt()).to_degrees(),
            predicted_sigma_deg: (2.0 / (info * captures as f64 * a)).sqrt().to_degrees(),
            tool_lever_m: tool_lever_m(kinematics, working_poses, j),
            via_rad: Vec::new(),
        });
    }
    Ok(tests)
}

/// The run's moves and captures, and its expected duration (s) for joints moving at
/// `speed_rad_s` with `settle_s` per move and `capture_s` per capture.
pub fn expected_duration_s(
    tests: &[JointTest],
    offsets_rad: &[f64],
    overshoot_rad: f64,
    speed_rad_s: f64,
    settle_s: f64,
    capture_s: f64,
) -> (usize, usize, f64) {
    let mut moves = 0;
    let mut captures = 0;
    let mut seconds = 0.0;
    let mut at: Option<Vec<f64>> = None;
    let go = |from: &mut Option<Vec<f64>>, to: &[f64], moves: &mut usize| {
        let travel = from.as_ref().map_or(0.0, |f| {
            f.iter()
                .zip(to)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        });
        *from = Some(to.to_vec());
        *moves += 1;
        travel / speed_rad_s.max(1e-9) + settle_s
    };
    for t in tests {
        for v in &t.via_rad {
            seconds += go(&mut at, v, &mut moves);
        }
        seconds += go(&mut at, &t.hold_rad, &mut moves);
        for o in offsets_rad {
            for sign in [-1.0, 1.0] {
                let mut q = t.hold_rad.clone();
                q[t.joint] += o + sign * overshoot_rad;
                seconds += go(&mut at, &q, &mut moves);
                q[t.joint] = t.hold_rad[t.joint] + o;
                seconds += go(&mut at, &q, &mut moves);
                captures += t.captures;
                seconds += t.captures as f64 * capture_s;
            }
        }
    }
    (moves, captures, seconds)
}

/// The largest joint difference between two poses (rad): how long a move takes at one speed.
fn joint_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// What one more move costs beside its travel, as travel (rad): its settling, so that of two
/// equally long chains of moves the one with fewer moves is taken.
const MOVE_COST_RAD: f64 = 0.05;

/// The shortest chain of straight moves from `from` to `to` through `nodes` (rad) where every
/// move passes `path_ok`, by the sum of the moves' largest joint differences and
/// `MOVE_COST_RAD` each (Dijkstra, the moves checked only as the search reaches them): the poses between, `Some(empty)` when the
/// straight move is safe, `None` when no chain of moves is.
pub fn route(
    from: &[f64],
    to: &[f64],
    nodes: &[Vec<f64>],
    mut path_ok: impl FnMut(&[f64], &[f64]) -> bool,
) -> Option<Vec<Vec<f64>>> {
    if path_ok(from, to) {
        return Some(Vec::new());
    }
    // Vertices: 0 = from, 1..=n the nodes, n + 1 = to.
    let n = nodes.len();
    let vertex = |i: usize| -> &[f64] {
        match i {
            0 => from,
            i if i <= n => &nodes[i - 1],
            _ => to,
        }
    };
    let mut dist = vec![f64::INFINITY; n + 2];
    let mut prev = vec![usize::MAX; n + 2];
    let mut done = vec![false; n + 2];
    dist[0] = 0.0;
    loop {
        let u = (0..n + 2)
            .filter(|&i| !done[i] && dist[i].is_finite())
            .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))?;
        if u == n + 1 {
            break;
        }
        done[u] = true;
        for v in 1..n + 2 {
            // The straight move from→to was refused above.
            if done[v] || (u == 0 && v == n + 1) {
                continue;
            }
            let d = dist[u] + joint_distance(vertex(u), vertex(v)) + MOVE_COST_RAD;
            if d < dist[v] && path_ok(vertex(u), vertex(v)) {
                dist[v] = d;
                prev[v] = u;
            }
        }
    }
    let mut via = Vec::new();
    let mut at = prev[n + 1];
    while at != 0 {
        via.push(vertex(at).to_vec());
        at = prev[at];
    }
    via.reverse();
    Some(via)
}

/// Fill in every test's [`JointTest::via_rad`]: the run goes from `start_rad` (where the arm
/// stands) to the first test's hold pose, and from each test's hold pose to the next's; where
/// a straight move fails `path_ok` (the safety box along the path), the shortest chain of
/// safe moves through `nodes` (e.g. the rig's preplan poses, whose order is safe) replaces it.
/// An error names the joint whose hold pose no chain of safe moves reaches.
pub fn route_tests(
    tests: &mut [JointTest],
    start_rad: &[f64],
    nodes: &[Vec<f64>],
    mut path_ok: impl FnMut(&[f64], &[f64]) -> bool,
) -> Result<()> {
    let mut at = start_rad.to_vec();
    for t in tests.iter_mut() {
        t.via_rad =
            route(&at, &t.hold_rad, nodes, &mut path_ok).ok_or_else(|| HipsError::Backlash {
                joint: t.joint,
                reason: format!(
                    "no chain of moves through the {} candidate poses reaches its hold pose \
                     {:?} rad from {:?} rad inside the safety box",
                    nodes.len(),
                    t.hold_rad,
                    at
                ),
            })?;
        at = t.hold_rad.clone();
    }
    Ok(())
}

#[cfg(test)]
#[path = "backlash_plan_tests.rs"]
mod tests;
