//! Opening two V4L2 cameras as one [`hips::hardware::StereoCamera`].

use super::{CameraConfig, PairingConfig, StereoPair, V4l2Source};
use crate::DriverError;

/// A stereo pair of V4L2 cameras: left = camera index 0, right = camera index 1.
pub type V4l2StereoCamera = StereoPair<V4l2Source, V4l2Source>;

/// Open and start both cameras, then pair them. The right camera is started second, so a USB
/// bandwidth shortage (ENOSPC) is reported on it, with the hint to use MJPEG or a lower size.
pub fn open_v4l2_stereo(
    left: &CameraConfig,
    right: &CameraConfig,
    pairing: PairingConfig,
) -> Result<V4l2StereoCamera, DriverError> {
    pairing.validate()?;
    let same = left.device == right.device
        || matches!(
            (std::fs::canonicalize(&left.device), std::fs::canonicalize(&right.device)),
            (Ok(a), Ok(b)) if a == b
        );
    if same {
        return Err(DriverError::CameraSetting {
            setting: "right".into(),
            what: format!(
                "left {} and right {} are the same device",
                left.device.display(),
                right.device.display()
            ),
        });
    }
    let l = V4l2Source::open(left)?;
    let r = V4l2Source::open(right)?;
    if l.mode().bus == r.mode().bus && !l.mode().bus.is_empty() {
        tracing::debug!("both cameras on bus {}", l.mode().bus);
    }
    StereoPair::new(l, r, pairing)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{parse_size, PixelFormat};
    use hips::hardware::StereoCamera;

    #[test]
    fn the_same_device_twice_is_refused() {
        let c = CameraConfig::new("/dev/video0");
        let e = open_v4l2_stereo(&c, &c, PairingConfig::default())
            .err()
            .unwrap();
        assert!(e.to_string().contains("same device"), "{e}");
    }

    /// Hardware test: `HIPS_TEST_CAMERAS=/dev/video0,/dev/video2 cargo test -p drivers -- --ignored camera`.
    #[test]
    #[ignore = "needs two cameras: set HIPS_TEST_CAMERAS=LEFT,RIGHT"]
    fn camera_hardware_stereo_capture() {
        let Ok(list) = std::env::var("HIPS_TEST_CAMERAS") else {
            panic!("set HIPS_TEST_CAMERAS=/dev/videoL,/dev/videoR");
        };
        let (l, r) = list.split_once(',').expect("HIPS_TEST_CAMERAS=LEFT,RIGHT");
        let format: PixelFormat = std::env::var("HIPS_TEST_CAMERA_FORMAT")
            .unwrap_or_else(|_| "mjpeg".into())
            .parse()
            .unwrap();
        let (w, h) = parse_size(
            &std::env::var("HIPS_TEST_CAMERA_SIZE").unwrap_or_else(|_| "640x480".into()),
        )
        .unwrap();
        let cfg = |d: &str| CameraConfig {
            format,
            width: w,
            height: h,
            ..CameraConfig::new(d)
        };
        let mut cam = open_v4l2_stereo(&cfg(l), &cfg(r), PairingConfig::default()).unwrap();
        for _ in 0..3 {
            let before = crate::camera::monotonic_now().unwrap();
            let p = StereoCamera::capture(&mut cam).unwrap();
            assert_eq!(p.left.image.dimensions(), (w, h));
            assert_eq!(p.right.image.dimensions(), (w, h));
            assert!(p.left.timestamp >= before && p.right.timestamp >= before);
            assert!(p.left.timestamp.abs_diff(p.right.timestamp) <= cam.config().max_skew);
            eprintln!("{:?}", cam.last_report());
        }
    }
}
