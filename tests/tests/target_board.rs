//! The target board as the cameras see it: the simulator renders a board with three dark disc
//! cues through the paper's distorting truth cameras (3 × 3 supersampled, blurred, noisy
//! 8-bit images), the real blob tracker finds the cues, and the HIPS core triangulates them
//! and builds the target frame (paper eqs. 3–6). Scored against the board's truth.

use hips::camera::CameraModel;
use hips::hardware::FiducialTracker;
use hips::target::triangulate_pixel;
use hips::target_frame::TargetFrame;
use hips_study::{StudySetup, Variant};
use mock_hw::render::RayModel;
use mock_hw::render::{Background, Exposure, RenderSettings, Renderer, Scene, TargetBoard};
use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use vision::blob::{BlobConfig, BlobTracker};

/// A 0.16 m board at `center` facing the left camera, with cues of radius 8 mm at
/// (0, 0), (60, 0) and (0, 50) mm in board coordinates.
fn board(center: Vector3<f64>, toward_camera: Vector3<f64>) -> TargetBoard {
    let n = toward_camera.normalize();
    let e_t = Vector3::y().cross(&n).normalize();
    let e_s = n.cross(&e_t);
    TargetBoard {
        center,
        e_t,
        e_s,
        size_m: 0.16,
        cues: vec![
            Vector2::new(-0.03, -0.025),
            Vector2::new(0.03, -0.025),
            Vector2::new(-0.03, 0.025),
        ],
        cue_radius_m: 0.008,
    }
}

fn render(model: &CameraModel, scene: &Scene, seed: u64) -> image::GrayImage {
    let mut r = Renderer::new(model.clone(), RenderSettings::default());
    let (w, h) = r.model().image_size();
    let reflectance = r.render(scene);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    Exposure::default().apply(&reflectance, w, h, &mut rng)
}

#[test]
fn rendered_board_cues_are_found_and_give_the_target_frame() {
    let setup = StudySetup::new(Variant::Paper, 1).unwrap();
    let cameras = &setup.truth_cameras;
    for (i, center) in [
        Vector3::new(0.52, 0.0, 0.30),
        Vector3::new(0.60, 0.10, 0.20),
    ]
    .into_iter()
    .enumerate()
    {
        let b = board(center, cameras[0].c - center);
        let truth_cues = b.cue_positions();
        let scene = Scene {
            fiducial: None,
            board: Some(b.clone()),
            background: Some(Background {
                point: Vector3::new(0.0, 0.0, 0.8),
                normal: Vector3::z(),
            }),
            sky: 0.7,
        };
        let mut found: Vec<[Vector2<f64>; 2]> = vec![[Vector2::zeros(); 2]; truth_cues.len()];
        for (k, model) in cameras.iter().enumerate() {
            let img = render(model, &scene, 10 * i as u64 + k as u64);
            let mut tracker = BlobTracker::new(BlobConfig {
                roi_half_size_px: 12.0,
                ..BlobConfig::default()
            })
            .unwrap();
            // Each cue as a person would pick it: a click a few pixels off, and the tracker
            // finds the one disc around it (the floor's texture has dark spots of its own).
            for (c, p) in truth_cues.iter().enumerate() {
                let want = model.project(p).unwrap();
                let click = want + Vector2::new(2.5, -2.0);
                let got = tracker
                    .find(&img, Some(click))
                    .unwrap()
                    .unwrap_or_else(|| panic!("board {i}, camera {k}: cue {c} not found"))
                    .center;
                assert!(
                    (got - want).norm() < 0.15,
                    "board {i}, camera {k}, cue {c}: found {got}, projects to {want}"
                );
                eprintln!(
                    "board {i}, camera {k}, cue {c}: {:.3} px",
                    (got - want).norm()
                );
                found[c][k] = got;
            }
        }
        let cues_m: Vec<Vector3<f64>> = found
            .iter()
            .map(|q| triangulate_pixel([&cameras[0], &cameras[1]], q).unwrap())
            .collect();
        for (c, (got, want)) in cues_m.iter().zip(&truth_cues).enumerate() {
            let err_mm = (got - want).norm() * 1000.0;
            eprintln!("board {i}, cue {c}: {err_mm:.3} mm");
            assert!(
                err_mm < 0.75,
                "board {i}, cue {c}: {err_mm:.2} mm from the truth"
            );
        }
        // The target 20 mm along ê_t and 10 mm along ê_s from cue 0, on the board.
        let frame = TargetFrame::from_cues(&cues_m).unwrap();
        let target = frame.target_point(&Vector3::new(0.02, 0.01, 0.0));
        let truth_frame = TargetFrame::from_cues(&truth_cues).unwrap();
        let truth_target = truth_frame.target_point(&Vector3::new(0.02, 0.01, 0.0));
        let err_mm = (target - truth_target).norm() * 1000.0;
        eprintln!("board {i}: target {err_mm:.3} mm");
        assert!(
            err_mm < 0.75,
            "board {i}: target {err_mm:.2} mm from the truth"
        );
        // ê_n points away from the arm's base, ê_t from cue 0 to cue 1.
        assert!(
            frame.e_t.dot(&b.e_t) > 0.999,
            "board {i}: ê_t {}",
            frame.e_t
        );
    }
}
