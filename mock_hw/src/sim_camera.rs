//! Simulated stereo cameras implementing [`hips::hardware::StereoCamera`]: each capture renders
//! both truth camera models' images of the scene with the fiducial where the simulated arm
//! really is (through a [`TruthHandle`]).
//!
//! Time: a capture advances the shared [`SimClock`] by one frame period; frames carry that time
//! and a sequence number. Injected capture faults stall for the timeout and return an error.

use std::collections::BTreeSet;
use std::time::Duration;

use hips::hardware::{Frame, StereoCamera, StereoFrame};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::clock::SimClock;
use crate::error::MockError;
use crate::render::post::{blur, blur_changed};
use crate::render::{Exposure, RayModel, Renderer, Scene};
use crate::sim_arm::TruthHandle;

/// Builds the scene for the arm's true link angles (rad): where the fiducial plate is, plus the
/// static board and background.
pub type SceneFn = Box<dyn FnMut(&[f64]) -> Scene + Send>;

/// A simulated, synchronised camera pair (index 0 left, 1 right).
pub struct SimStereo<M: RayModel> {
    renderers: [Renderer<M>; 2],
    exposure: Exposure,
    truth: TruthHandle,
    scene_of: SceneFn,
    clock: SimClock,
    frame_period: Duration,
    timeout: Duration,
    sequence: u64,
    rng: ChaCha8Rng,
    fail_captures: BTreeSet<usize>,
    captures: usize,
    /// Per camera: the blurred static image and the renderer's static generation it was made
    /// from. Only the regions of interest change between frames, so only they are blurred anew.
    blurred_static: [Option<(u64, Vec<f64>)>; 2],
    /// Per camera: the reflectance and blurred images of the last frame, buffers reused frame
    /// after frame.
    scratch: [Scratch; 2],
}

/// One camera's frame buffers.
#[derive(Default)]
struct Scratch {
    reflectance: Vec<f64>,
    blurred: Vec<f64>,
}

impl<M: RayModel> SimStereo<M> {
    /// A camera pair rendering with `renderers` (truth models), `exposure` and noise seed `seed`,
    /// following the arm through `truth`.
    pub fn new(
        renderers: [Renderer<M>; 2],
        exposure: Exposure,
        truth: TruthHandle,
        scene_of: SceneFn,
        clock: SimClock,
        seed: u64,
    ) -> Self {
        Self {
            renderers,
            exposure,
            truth,
            scene_of,
            clock,
            frame_period: Duration::from_millis(33),
            timeout: Duration::from_secs(1),
            sequence: 0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            fail_captures: BTreeSet::new(),
            captures: 0,
            blurred_static: [None, None],
            scratch: Default::default(),
        }
    }

    /// Make capture number `index` (0-based) stall and fail.
    pub fn fail_capture(mut self, index: usize) -> Self {
        self.fail_captures.insert(index);
        self
    }

    /// The scene as it is now.
    pub fn scene(&mut self) -> Scene {
        let q = self.truth.link_angles();
        (self.scene_of)(&q)
    }

    /// The renderers (truth models).
    pub fn renderers(&self) -> &[Renderer<M>; 2] {
        &self.renderers
    }

    fn frame(&self, image: image::GrayImage) -> Frame {
        Frame {
            image,
            timestamp: self.clock.now(),
            sequence: self.sequence,
        }
    }
}

/// The blurred reflectance image of `scene` through `renderer`: only its regions of interest
/// drawn and blurred anew over `cache`, the blurred static image of the renderer's static
/// generation (rebuilt when that changes).
fn blurred<M: RayModel>(
    renderer: &mut Renderer<M>,
    cache: &mut Option<(u64, Vec<f64>)>,
    sigma_px: f64,
    scene: &Scene,
    scratch: &mut Scratch,
) {
    let (w, h) = renderer.model().image_size();
    let (w, h) = (w as usize, h as usize);
    let rois = renderer.render_with_rois(scene, &mut scratch.reflectance);
    let generation = renderer.static_generation();
    let base = match cache.take() {
        Some((g, b)) if g == generation => b,
        _ => blur(&renderer.static_reflectance(), w, h, sigma_px),
    };
    blur_changed(
        &scratch.reflectance,
        w,
        h,
        sigma_px,
        &base,
        &rois,
        &mut scratch.blurred,
    );
    *cache = Some((generation, base));
}

impl<M: RayModel + Send> StereoCamera for SimStereo<M> {
    type Error = MockError;

    fn capture(&mut self) -> Result<StereoFrame, MockError> {
        let index = self.captures;
        self.captures += 1;
        if self.fail_captures.contains(&index) {
            self.clock.advance(self.timeout);
            return Err(MockError::CameraStall {
                capture: index,
                timeout_s: self.timeout.as_secs_f64(),
            });
        }
        self.clock.advance(self.frame_period);
        let scene = self.scene();
        // Both images drawn at once on two threads (the renderers are independent); the noise
        // is then drawn left first, from the one stream, as before.
        let sigma = self.exposure.blur_sigma_px;
        let [r0, r1] = &mut self.renderers;
        let [c0, c1] = &mut self.blurred_static;
        let [s0, s1] = &mut self.scratch;
        std::thread::scope(|s| {
            let right = s.spawn(|| blurred(r1, c1, sigma, &scene, s1));
            blurred(r0, c0, sigma, &scene, s0);
            right.join()
        })
        .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        let size = |r: &Renderer<M>| r.model().image_size();
        let ((w0, h0), (w1, h1)) = (size(&self.renderers[0]), size(&self.renderers[1]));
        let [s0, s1] = &self.scratch;
        let left_image = self.exposure.sense(&s0.blurred, w0, h0, &mut self.rng);
        let right_image = self.exposure.sense(&s1.blurred, w1, h1, &mut self.rng);
        let left = self.frame(left_image);
        let right = self.frame(right_image);
        self.sequence += 1;
        Ok(StereoFrame { left, right })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{Fiducial, FiducialPattern, Outside, RenderSettings};
    use crate::sim_arm::{SimArm, SimArmConfig, TruthKinematics};
    use crate::testutil::Pinhole;
    use hips::hardware::Arm;
    use nalgebra::Vector3;

    /// One prismatic-like joint: the fiducial moves along x with q (m per rad), 0.5 m ahead.
    struct Slider;
    impl TruthKinematics for Slider {
        fn joint_count(&self) -> usize {
            1
        }
        fn fiducial_position(&self, q: &[f64]) -> Result<Vector3<f64>, MockError> {
            Ok(Vector3::new(0.1 * q[0], 0.0, 0.5))
        }
        fn tool_position(&self, q: &[f64]) -> Result<Vector3<f64>, MockError> {
            self.fiducial_position(q)
        }
    }

    fn rig() -> (SimArm<Slider>, SimStereo<Pinhole>) {
        let clock = SimClock::new();
        let arm = SimArm::new(Slider, SimArmConfig::ideal(1), clock.clone()).unwrap();
        let settings = RenderSettings {
            supersample: 2,
            roi_margin_px: 2.0,
            outside: Outside::Flat(crate::render::scene::PLATE_REFLECTANCE),
        };
        let renderers = [
            Renderer::new(Pinhole::new(200.0, (64, 48)), settings),
            Renderer::new(Pinhole::new(200.0, (64, 48)), settings),
        ];
        let scene_of: SceneFn = Box::new(|q: &[f64]| Scene {
            sky: crate::render::scene::PLATE_REFLECTANCE,
            ..disc_scene(q)
        });
        let exposure = Exposure {
            noise_sigma_dn: 0.0,
            blur_sigma_px: 0.0,
            ..Exposure::default()
        };
        let cams = SimStereo::new(renderers, exposure, arm.truth_handle(), scene_of, clock, 3)
            .fail_capture(1);
        (arm, cams)
    }

    /// The slider's 40 mm disc where the arm puts it, nothing else (sky 0).
    fn disc_scene(q: &[f64]) -> Scene {
        Scene {
            fiducial: Some(Fiducial {
                center: Slider.fiducial_position(q).unwrap_or_default(),
                s_axis: Vector3::x(),
                t_axis: Vector3::y(),
                size_m: 0.04,
                pattern: FiducialPattern::Disc,
            }),
            board: None,
            background: None,
            sky: 0.0,
        }
    }

    /// Column of the centroid of darkness below the plate's white.
    fn dark_centroid_x(img: &image::GrayImage) -> f64 {
        let white = f64::from(img.get_pixel(0, 0).0[0]);
        let (mut sx, mut s) = (0.0, 0.0);
        for (x, _, p) in img.enumerate_pixels() {
            let d = white - f64::from(p.0[0]);
            sx += d * f64::from(x);
            s += d;
        }
        sx / s
    }

    #[test]
    fn frames_are_the_whole_render_and_exposure_to_the_bit() {
        // What the pair keeps between frames (rays, the blurred background) changes nothing:
        // each frame is a fresh renderer's image through `Exposure::apply`, the same draws.
        let clock = SimClock::new();
        let mut arm = SimArm::new(Slider, SimArmConfig::ideal(1), clock.clone()).unwrap();
        let settings = RenderSettings::default();
        let model = || Pinhole::new(200.0, (64, 48));
        let scene_at = |q: &[f64]| Scene {
            background: Some(crate::render::Background {
                point: Vector3::new(0.0, 0.0, 0.9),
                normal: Vector3::new(0.0, 0.3, -1.0).normalize(),
            }),
            sky: 0.7,
            ..disc_scene(q)
        };
        let exposure = Exposure::default();
        let mut cams = SimStereo::new(
            [
                Renderer::new(model(), settings),
                Renderer::new(model(), settings),
            ],
            exposure,
            arm.truth_handle(),
            Box::new(scene_at),
            clock,
            9,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut moved = 0;
        for q in [0.0, 0.3, 0.31, -0.4] {
            arm.move_to(&[q], Duration::from_secs(10)).unwrap();
            let frame = cams.capture().unwrap();
            let scene = scene_at(&[q]);
            for image in [&frame.left.image, &frame.right.image] {
                let reflectance = Renderer::new(model(), settings).render(&scene);
                let expected = exposure.apply(&reflectance, 64, 48, &mut rng);
                assert_eq!(image.as_raw(), expected.as_raw(), "q = {q}");
            }
            moved += usize::from(dark_centroid_x(&frame.left.image) > 40.0);
        }
        assert_eq!(moved, 2, "the disc moved with the arm (q = 0.3 and 0.31)");
    }

    #[test]
    fn frames_follow_the_arm_and_the_clock() {
        let (mut arm, mut cams) = rig();
        let f0 = cams.capture().unwrap();
        assert_eq!(f0.left.image.dimensions(), (64, 48));
        let c0 = dark_centroid_x(&f0.left.image);
        assert!((c0 - 31.5).abs() < 0.1, "{c0}");
        assert!(matches!(
            cams.capture(),
            Err(MockError::CameraStall { capture: 1, .. })
        ));
        arm.move_to(&[0.5], Duration::from_secs(10)).unwrap();
        let f2 = cams.capture().unwrap();
        // 0.05 m at 0.5 m with f = 200 px: 20 px to the right.
        let c = dark_centroid_x(&f2.left.image);
        assert!((c - 51.5).abs() < 0.1, "{c}");
        assert!(f2.left.timestamp > f0.left.timestamp + Duration::from_millis(500));
        assert_eq!(f2.left.sequence, f0.left.sequence + 1);
        assert_eq!(f2.left.timestamp, f2.right.timestamp);
    }
}
