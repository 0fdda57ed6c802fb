use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use super::*;

fn stop(joint: usize, goal_deg: f64, approach: Approach, b_deg: f64, noise: f64) -> BacklashStop {
    let half = b_deg.to_radians() / 2.0;
    let goal = goal_deg.to_radians();
    let truth = match approach {
        Approach::Up => goal - half,
        Approach::Down => goal + half,
    };
    BacklashStop {
        joint,
        goal_rad: goal,
        approach,
        encoder_rad: goal,
        measured_rad: Some(truth + noise),
        measured_sigma_rad: Some(1e-4),
        points: Vec::new(),
    }
}

fn opts(angles: usize) -> AnalysisOptions {
    AnalysisOptions {
        angles_planned: angles,
        ..AnalysisOptions::default()
    }
}

#[test]
fn a_dead_band_is_recovered_per_joint_from_centre_angles() {
    let mut stops = Vec::new();
    let noise = [1e-4, -2e-4, 0.5e-4, 1.5e-4, -1e-4];
    for (k, g) in [-20.0, -10.0, 0.0, 10.0, 20.0].into_iter().enumerate() {
        stops.push(stop(0, g, Approach::Up, 0.25, noise[k]));
        stops.push(stop(0, g, Approach::Down, 0.25, -noise[k]));
        stops.push(stop(2, g, Approach::Up, 0.9, 0.0));
        stops.push(stop(2, g, Approach::Down, 0.9, 0.0));
    }
    let r = analyse(&stops, &opts(5)).unwrap();
    assert_eq!(r.len(), 2);
    assert!((r[0].backlash_deg - 0.25).abs() < 3.0 * r[0].backlash_sigma_deg + 1e-9);
    assert!(r[0].backlash_sigma_deg > 0.0);
    assert!(r[0].backlash_sigma_deg >= r[0].spread_sigma_deg);
    // σ 1e-4 rad per stop, 5 pairs of equal weight: √(2e-8 / 5) rad.
    let prop = (2e-8f64 / 5.0).sqrt();
    assert!((r[0].propagated_sigma_deg - prop.to_degrees()).abs() < 1e-12);
    assert!((r[1].backlash_sigma_deg - prop.to_degrees()).abs() < 1e-12);
    assert!((r[1].backlash_deg - 0.9).abs() < 1e-9);
    assert_eq!(r[1].pairs, 5);
    assert_eq!(r[1].status, BacklashStatus::Measured);
}

#[test]
fn an_encoder_that_sees_the_play_leaves_no_hidden_backlash() {
    let mut stops = Vec::new();
    for g in [0.0, 10.0] {
        for a in [Approach::Up, Approach::Down] {
            let mut s = stop(1, g, a, 0.5, 0.0);
            s.encoder_rad = s.measured_rad.unwrap();
            stops.push(s);
        }
    }
    let r = analyse(&stops, &opts(2)).unwrap();
    assert!(r[0].backlash_deg.abs() < 1e-9);
    assert!((r[0].camera_hysteresis_deg - 0.5).abs() < 1e-9);
    assert!((r[0].encoder_hysteresis_deg - 0.5).abs() < 1e-9);
}

#[test]
fn a_joint_never_seen_from_both_sides_is_not_observable_for_view() {
    let mut s = stop(3, 0.0, Approach::Down, 0.25, 0.0);
    s.measured_rad = None;
    let stops = vec![stop(3, 0.0, Approach::Up, 0.25, 0.0), s];
    let r = analyse(&stops, &opts(4)).unwrap();
    match &r[0].status {
        BacklashStatus::NotObservable { reason, detail } => {
            assert_eq!(*reason, Unobservable::View);
            assert!(detail.contains("4 test angles"), "{detail}");
        }
        other => panic!("{other:?}"),
    }
}

/// A tag's four corners at `centre` (side `side_m`, in the plane normal to `normal`), turned by
/// `theta` about the axis `axis` through `origin`, with covariance `sigma_m`² per axis.
fn corners(
    centre: Vector3<f64>,
    normal: Vector3<f64>,
    side_m: f64,
    origin: Vector3<f64>,
    axis: Vector3<f64>,
    theta: f64,
    sigma_m: f64,
) -> Vec<MeasuredPoint> {
    let n = normal.normalize();
    let a = n.cross(&Vector3::new(0.3, 0.5, 0.8)).normalize();
    let b = n.cross(&a);
    let rot = Rotation3::from_axis_angle(&Unit::new_normalize(axis), theta);
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .iter()
        .map(|&(sa, sb)| {
            let p0 = centre + 0.5 * side_m * (sa * a + sb * b);
            let p = origin + rot * (p0 - origin);
            MeasuredPoint {
                position_m: p,
                covariance_m2: Matrix3::identity() * sigma_m * sigma_m,
                velocity_m_per_rad: axis.normalize().cross(&(p - origin)),
            }
        })
        .collect()
}

fn pose_stops(
    joint: usize,
    b_deg: f64,
    centre: Vector3<f64>,
    axis: Vector3<f64>,
    sigma_m: f64,
) -> Vec<BacklashStop> {
    let mut stops = Vec::new();
    for g in [-4.0f64, 0.0, 4.0] {
        for (approach, sign) in [(Approach::Up, -1.0), (Approach::Down, 1.0)] {
            let theta = g.to_radians() + sign * 0.5 * b_deg.to_radians();
            stops.push(BacklashStop {
                joint,
                goal_rad: g.to_radians(),
                approach,
                encoder_rad: g.to_radians(),
                measured_rad: None,
                measured_sigma_rad: None,
                points: corners(
                    centre,
                    Vector3::new(-1.0, 0.0, 0.0),
                    0.04,
                    Vector3::zeros(),
                    axis,
                    theta,
                    sigma_m,
                ),
            });
        }
    }
    stops
}

#[test]
fn the_tags_corners_measure_a_joint_whose_axis_passes_through_the_tag() {
    // A wrist roll: the axis runs through the tag's centre along its normal, so the centre
    // does not move at all; the corners turn on a 28 mm lever.
    let centre = Vector3::new(0.5, 0.0, 0.0);
    let stops = pose_stops(4, 1.0, centre, Vector3::x(), 1e-5);
    let r = analyse(&stops, &opts(3)).unwrap();
    assert_eq!(r[0].status, BacklashStatus::Measured, "{:?}", r[0]);
    assert!(
        (r[0].backlash_deg - 1.0).abs() < 1e-9,
        "{}",
        r[0].backlash_deg
    );
    // σ: 1/√(Σ dᵀWd) per pair, W = 1/(2σ²), |d| = √2·0.02 m at each of four corners (to
    // 1e-4: the mean tangent of the two stops is shorter by cos(Δθ/2)).
    let per_pair = (2.0 * 1e-10f64 / (4.0 * 8e-4)).sqrt();
    let expect = (per_pair / 3f64.sqrt()).to_degrees();
    assert!(
        (r[0].propagated_sigma_deg / expect - 1.0).abs() < 1e-4,
        "{} vs {expect}",
        r[0].propagated_sigma_deg
    );
    assert!(r[0].fiducial_lever_m < 1e-9);
}

#[test]
fn noisy_corners_near_the_axis_are_not_observable_for_the_tag_size() {
    let centre = Vector3::new(0.5, 0.0, 0.0);
    let stops = pose_stops(4, 1.0, centre, Vector3::x(), 2e-4);
    let r = analyse(&stops, &opts(3)).unwrap();
    match &r[0].status {
        BacklashStatus::NotObservable { reason, detail } => {
            assert_eq!(*reason, Unobservable::TagSize, "{detail}");
            assert!(detail.contains("above the 0.100° limit"), "{detail}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_long_lever_with_the_same_noise_is_measured() {
    // A pitch axis 0.3 m from the tag: the same corner noise now resolves the joint well.
    let centre = Vector3::new(0.3, 0.0, 0.0);
    let stops = pose_stops(1, 0.4, centre, Vector3::y(), 2e-4);
    let r = analyse(&stops, &opts(3)).unwrap();
    assert_eq!(r[0].status, BacklashStatus::Measured, "{:?}", r[0]);
    assert!((r[0].backlash_deg - 0.4).abs() < 1e-9);
    assert!((r[0].fiducial_lever_m - 0.3).abs() < 1e-3);
    let t = r[0].clone().with_tool_lever(0.35);
    let mm = t.at_tool_mm.unwrap();
    assert!((mm - 0.4f64.to_radians() * 350.0).abs() < 1e-9, "{mm}");
}

#[test]
fn clearly_negative_backlash_is_a_finding_not_a_value() {
    let centre = Vector3::new(0.3, 0.0, 0.0);
    let mut stops = pose_stops(1, 0.0, centre, Vector3::y(), 1e-5);
    // The encoder claims 0.3° of hysteresis the cameras do not see.
    for s in &mut stops {
        if s.approach == Approach::Down {
            s.encoder_rad += 0.3f64.to_radians();
        }
    }
    let r = analyse(&stops, &opts(3)).unwrap();
    match &r[0].status {
        BacklashStatus::Negative { detail } => assert!(detail.contains("0.300°"), "{detail}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn repeated_passes_over_one_angle_make_pairs_of_their_own() {
    let mut stops = Vec::new();
    for noise in [1e-4, -1e-4, 2e-4] {
        stops.push(stop(0, 5.0, Approach::Up, 0.3, noise));
        stops.push(stop(0, 5.0, Approach::Down, 0.3, 0.0));
    }
    let r = analyse(&stops, &opts(1)).unwrap();
    assert_eq!(r[0].pairs, 3);
    assert!(r[0].spread_sigma_deg > 0.0);
}

#[test]
fn a_wrong_lever_is_measured_by_the_joints_own_motion_and_removed() {
    // The nominal kinematics put the fiducial 5 % farther from the axis than it is: every
    // camera angle would come out 5 % short.
    let centre = Vector3::new(0.3, 0.0, 0.0);
    let mut stops = pose_stops(1, 0.6, centre, Vector3::y(), 1e-6);
    for s in &mut stops {
        for p in &mut s.points {
            p.velocity_m_per_rad *= 1.05;
        }
    }
    let r = analyse(&stops, &opts(3)).unwrap();
    assert!(
        (r[0].camera_scale - 1.0 / 1.05).abs() < 1e-3,
        "{}",
        r[0].camera_scale
    );
    assert!(
        (r[0].backlash_deg - 0.6).abs() < 1e-3,
        "{}",
        r[0].backlash_deg
    );
}
