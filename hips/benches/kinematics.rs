//! Speed of the kinematics the HIPS loop calls most: fiducial FK, the parameter Jacobian the
//! estimator uses, DLS IK (reachable and unreachable) and the paper arm's closed form.
//! Run: `cargo bench -p hips --bench kinematics`.

use std::f64::consts::FRAC_PI_4;

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use hips::kinematics::{paper_arm_ik, Branch, Chain, IkOptions, JointSign, PAPER_ARM_LENGTHS_M};
use nalgebra::Vector3;

fn bench(c: &mut Criterion) {
    let arm = Chain::paper_arm();
    let q = [0.2, 0.3, 0.9, -0.4];
    c.bench_function("paper_arm fiducial_position", |b| {
        b.iter(|| arm.fiducial_position(black_box(&q)))
    });
    c.bench_function("paper_arm fk_param_jacobian", |b| {
        b.iter(|| arm.fk_param_jacobian(black_box(&q)))
    });
    let opts = IkOptions::tool_pitch(FRAC_PI_4).with_branch(Branch::Require(JointSign {
        joint: 2,
        positive: true,
    }));
    let reachable = Vector3::new(0.52, 0.1, 0.3);
    c.bench_function("paper_arm solve_ik reachable", |b| {
        b.iter(|| arm.solve_ik(black_box(&reachable), &[0.0; 4], &opts))
    });
    let unreachable = Vector3::new(0.7, -0.2, 0.3);
    c.bench_function("paper_arm solve_ik unreachable", |b| {
        b.iter(|| arm.solve_ik(black_box(&unreachable), &[0.0; 4], &opts))
    });
    c.bench_function("paper_arm_ik closed form", |b| {
        b.iter(|| paper_arm_ik(PAPER_ARM_LENGTHS_M, black_box(&reachable), FRAC_PI_4, true))
    });
    let omx = Chain::openmanipulator_x();
    let target = Vector3::new(0.2, -0.05, 0.1);
    let omx_opts = IkOptions::tool_pitch(0.2);
    c.bench_function("openmanipulator_x solve_ik", |b| {
        b.iter(|| omx.solve_ik(black_box(&target), &[0.0; 4], &omx_opts))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
