//! Speed of the simulation study (one seed, paper variant, the three paper methods) and of
//! rendering one 640 × 480 frame of the realistic scene.

use criterion::{criterion_group, criterion_main, Criterion};
use hips_study::{oracle_loop, run_study, RunOptions, StudySetup, Variant};
use mock_hw::render::{
    Background, Fiducial, FiducialPattern, RenderSettings, Renderer, Scene, TagPattern,
};
use nalgebra::Vector3;

fn study(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim_study");
    group.sample_size(10);
    group.bench_function("paper_variant_one_seed", |b| {
        b.iter(|| {
            let setup = StudySetup::new(Variant::Paper, 1).unwrap();
            let mut l = oracle_loop(&setup, 1).unwrap();
            run_study(&setup, 1, &mut l, &RunOptions::default()).unwrap()
        })
    });
    group.finish();
}

fn render(c: &mut Criterion) {
    let setup = StudySetup::new(Variant::Realistic, 1).unwrap();
    let scene = Scene {
        fiducial: Some(Fiducial {
            center: Vector3::new(0.55, 0.0, 0.2),
            s_axis: Vector3::y(),
            t_axis: Vector3::new(-1.0, 0.0, 1.0).normalize(),
            size_m: 0.06,
            pattern: FiducialPattern::Tag(TagPattern::tag36h11(0).unwrap()),
        }),
        board: None,
        background: Some(Background {
            point: Vector3::new(0.0, 0.0, 0.45),
            normal: Vector3::z(),
        }),
        sky: 0.7,
    };
    let mut renderer = Renderer::new(setup.truth_cameras[0].clone(), RenderSettings::default());
    renderer.render(&scene); // builds the ray cache once
    c.bench_function("render_640x480_tag_frame", |b| {
        b.iter(|| renderer.render(&scene))
    });
}

criterion_group!(benches, study, render);
criterion_main!(benches);
