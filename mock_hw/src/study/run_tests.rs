use super::*;
use crate::study::setup::Variant;

fn run(variant: Variant, grid: Vec<usize>, methods: Vec<Method>) -> StudyReport {
    let setup = StudySetup::new(variant, 3).unwrap();
    let mut arm = SimArm::new(
        setup.truth_arm.clone(),
        setup.arm.clone(),
        crate::SimClock::new(),
    )
    .unwrap();
    let mut oracle = OracleStereo::new(setup.truth_cameras.clone(), setup.sigma_px, 3).unwrap();
    let options = RunOptions {
        methods,
        grid_subset: Some(grid),
        trace_grid_index: None,
        preplan_candidates: 4000,
    };
    run_study(&setup, 3, &mut arm, &mut oracle, &options).unwrap()
}

#[test]
fn paper_ordering_standard_static_online() {
    // Four mid-workspace targets: both z levels, two ranges.
    let r = run(
        Variant::Paper,
        vec![22, 23, 32, 33],
        Method::paper_methods(),
    );
    assert_eq!(r.targets.len(), 4);
    assert_eq!(r.preplan.poses, 40);
    assert_eq!(r.preplan.observed, 40);
    let mean = |name: &str| {
        r.methods
            .iter()
            .find(|m| m.name == name)
            .map(|m| m.stats.mean_mm)
            .unwrap()
    };
    let (s, st, on) = (mean("standard"), mean("static"), mean("online"));
    assert!(s > 10.0, "flight standard {s} mm");
    assert!(s > st && st > on, "standard {s}, static {st}, online {on}");
    assert!(on < 3.0, "online {on} mm");
    for m in &r.methods {
        assert!(m.failures.is_empty(), "{}: {:?}", m.name, m.failures);
    }
    let t = r.trace.as_ref().unwrap();
    assert_eq!(t.left_px.len(), 20);
}

#[test]
fn unreachable_targets_are_dropped() {
    let r = run(Variant::Paper, vec![0, 59], vec![Method::Standard]);
    // Counted either way, never silently lost.
    assert_eq!(
        r.targets.len() + r.unreachable.len() + r.not_visible.len(),
        2
    );
}
