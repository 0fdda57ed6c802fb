use super::*;

/// A planar two-link arm (1 m, 1 m) for the tests.
struct Planar;

impl TruthKinematics for Planar {
    fn joint_count(&self) -> usize {
        2
    }
    fn fiducial_position(&self, q: &[f64]) -> Result<Vector3<f64>, MockError> {
        self.tool_position(q)
    }
    fn tool_position(&self, q: &[f64]) -> Result<Vector3<f64>, MockError> {
        let a = q[0];
        let b = q[0] + q[1];
        Ok(Vector3::new(a.cos() + b.cos(), a.sin() + b.sin(), 0.0))
    }
}

const LONG: Duration = Duration::from_secs(100);

fn arm(config: SimArmConfig) -> SimArm<Planar> {
    SimArm::new(Planar, config, SimClock::new()).unwrap()
}

#[test]
fn backlash_depends_on_approach_direction() {
    let mut c = SimArmConfig::ideal(2);
    let band = 0.25f64.to_radians();
    c.backlash_rad = vec![band, band];
    let mut a = arm(c);
    // Approach 0.5 rad from below, then from above.
    a.move_to(&[0.3, 0.0], LONG).unwrap();
    a.move_to(&[0.5, 0.0], LONG).unwrap();
    let from_below = a.truth_link_angles()[0];
    a.move_to(&[0.7, 0.0], LONG).unwrap();
    a.move_to(&[0.5, 0.0], LONG).unwrap();
    let from_above = a.truth_link_angles()[0];
    assert!((from_below - (0.5 - band / 2.0)).abs() < 1e-12);
    assert!((from_above - (0.5 + band / 2.0)).abs() < 1e-12);
    // The encoder reads the motor: the same in both cases.
    assert!((a.read_joints().unwrap()[0] - 0.5).abs() < 1e-12);
    // A small reversal inside the band does not move the link.
    a.move_to(&[0.5 + band / 4.0, 0.0], LONG).unwrap();
    assert!((a.truth_link_angles()[0] - from_above).abs() < 1e-12);
}

#[test]
fn readings_are_whole_counts() {
    let mut c = SimArmConfig::ideal(2);
    c.counts_per_turn = Some(4096);
    c.rest_noise_rad = 1e-4;
    let mut a = arm(c);
    let step = std::f64::consts::TAU / 4096.0;
    let r = a.move_to(&[0.123_456, -0.654_321], LONG).unwrap();
    for q in &r {
        let counts = q / step;
        assert!((counts - counts.round()).abs() < 1e-9, "{counts}");
    }
    assert!((r[0] - 0.123_456).abs() <= step);
    assert!((r[1] + 0.654_321).abs() <= step);
}

#[test]
fn limits_refuse_before_moving() {
    let mut c = SimArmConfig::ideal(2);
    c.limits_rad = vec![(-1.0, 1.0), (-0.5, 0.5)];
    let mut a = arm(c);
    a.move_to(&[0.2, 0.1], LONG).unwrap();
    let before = a.truth_link_angles();
    let t0 = a.clock().now();
    let err = a.move_to(&[0.3, 0.6], LONG).unwrap_err();
    assert!(
        matches!(err, MockError::JointLimit { joint: 1, .. }),
        "{err}"
    );
    assert_eq!(a.truth_link_angles(), before);
    assert_eq!(a.clock().now(), t0);
    assert!(matches!(
        a.move_to(&[f64::NAN, 0.0], LONG),
        Err(MockError::NotFinite { .. })
    ));
    assert!(matches!(
        a.move_to(&[0.0], LONG),
        Err(MockError::JointCount { .. })
    ));
}

#[test]
fn motion_time_is_simulated() {
    let mut c = SimArmConfig::ideal(2);
    c.speed_rad_s = 2.0;
    c.settle = Duration::from_millis(100);
    let mut a = arm(c);
    a.move_to(&[1.0, -0.4], LONG).unwrap();
    assert!((a.clock().now().as_secs_f64() - 0.6).abs() < 1e-9);
    // Too short a timeout: caught on the way, partway there.
    let err = a
        .move_to(&[-1.0, -0.4], Duration::from_millis(550))
        .unwrap_err();
    assert!(matches!(err, MockError::Timeout { .. }), "{err}");
    let q = a.truth_link_angles()[0];
    assert!(q > -1.0 && q < 1.0, "{q}");
}

#[test]
fn offsets_and_sag_move_the_truth_not_the_reading() {
    let mut c = SimArmConfig::ideal(2);
    c.joint_offset_rad = vec![0.01, -0.02];
    c.sag = Some(GravitySag {
        compliance_rad: vec![0.0, 0.003],
        pitch_joints: vec![true, true],
    });
    let mut a = arm(c);
    let r = a.move_to(&[0.0, 0.0], LONG).unwrap();
    assert_eq!(r, vec![0.0, 0.0]);
    let t = a.truth_link_angles();
    assert!((t[0] - 0.01).abs() < 1e-12);
    let pitch = 0.01 - 0.02;
    assert!((t[1] - (-0.02 + 0.003 * f64::cos(pitch))).abs() < 1e-12);
    let p = a.truth_tool_position().unwrap();
    assert!((p - Planar.tool_position(&t).unwrap()).norm() < 1e-15);
}

#[test]
fn fault_plan_is_followed() {
    let mut c = SimArmConfig::ideal(2);
    c.faults = FaultPlan::none()
        .on_move(1, Fault::FailMove)
        .on_move(
            2,
            Fault::Stall {
                joint: 0,
                fraction: 0.5,
            },
        )
        .on_move(3, Fault::ReportError("overload".into()))
        .on_move(4, Fault::ReadError);
    let mut a = arm(c);
    a.move_to(&[0.2, 0.0], LONG).unwrap();
    assert!(matches!(
        a.move_to(&[0.4, 0.0], LONG),
        Err(MockError::Injected(_))
    ));
    assert!((a.truth_link_angles()[0] - 0.2).abs() < 1e-12);
    assert!(matches!(
        a.move_to(&[0.6, 0.1], LONG),
        Err(MockError::Timeout { move_index: 2, .. })
    ));
    assert!((a.truth_link_angles()[0] - 0.4).abs() < 1e-12);
    assert!((a.truth_link_angles()[1] - 0.1).abs() < 1e-12);
    let e = a.move_to(&[0.0, 0.0], LONG).unwrap_err();
    assert!(e.to_string().contains("overload"), "{e}");
    assert!(a.move_to(&[0.1, 0.0], LONG).is_err());
    assert!(a.read_joints().is_ok());
    assert_eq!(a.move_count(), 5);
}

#[test]
fn rest_noise_is_seeded() {
    let mut c = SimArmConfig::ideal(2);
    c.rest_noise_rad = 1e-3;
    c.seed = 7;
    let mut a = arm(c.clone());
    let mut b = arm(c.clone());
    c.seed = 8;
    let mut d = arm(c);
    let ra = a.move_to(&[0.3, 0.3], LONG).unwrap();
    let rb = b.move_to(&[0.3, 0.3], LONG).unwrap();
    let rd = d.move_to(&[0.3, 0.3], LONG).unwrap();
    assert_eq!(ra, rb);
    assert_ne!(ra, rd);
}

#[test]
fn truth_handle_follows_the_link() {
    let mut c = SimArmConfig::ideal(2);
    c.backlash_rad = vec![0.01, 0.0];
    let mut a = arm(c);
    let h = a.truth_handle();
    a.move_to(&[0.5, -0.25], LONG).unwrap();
    assert_eq!(h.link_angles(), a.truth_link_angles());
    assert!((h.link_angles()[0] - 0.495).abs() < 1e-12);
}

proptest::proptest! {
    /// Whatever the sequence of goals, the link stays within half the dead band of the motor,
    /// and the reading is the motor angle to within half a count.
    #[test]
    fn link_stays_within_the_dead_band(goals in proptest::collection::vec(-1.0f64..1.0, 1..12)) {
        let mut c = SimArmConfig::ideal(2);
        let band = 0.9f64.to_radians();
        c.backlash_rad = vec![band, band];
        c.counts_per_turn = Some(4096);
        let step = std::f64::consts::TAU / 4096.0;
        let mut a = arm(c);
        for g in goals {
            let r = a.move_to(&[g, -g], LONG).unwrap();
            let t = a.truth_link_angles();
            for j in 0..2 {
                let goal = if j == 0 { g } else { -g };
                proptest::prop_assert!((r[j] - goal).abs() <= 0.5 * step + 1e-12);
                proptest::prop_assert!((t[j] - r[j]).abs() <= 0.5 * band + 1e-12);
            }
        }
    }
}
