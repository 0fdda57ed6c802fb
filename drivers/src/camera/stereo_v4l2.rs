//! Opening two V4L2 cameras, or one side-by-side module, as a [`hips::hardware::StereoCamera`],
//! after checking the cameras' USB identity against the one the configuration records.

use std::path::Path;

use super::side_by_side::SideBySide;
use super::{
    check_pair_identity, usb_identity, CameraConfig, PairingConfig, StereoPair, V4l2Source,
};
use crate::DriverError;

/// A stereo pair of V4L2 cameras: left = camera index 0, right = camera index 1.
pub type V4l2StereoCamera = StereoPair<V4l2Source, V4l2Source>;

/// A side-by-side stereo module on one V4L2 device.
pub type V4l2SideBySideCamera = SideBySide<V4l2Source>;

/// Where sysfs is (the identity of a device node is read there).
const SYS: &str = "/sys";

/// Check the recorded identities (`CameraConfig::identity`) of the cameras at `configs`
/// against sysfs under `sys_root`: a swap or a stranger is refused.
pub fn check_identities(configs: [&CameraConfig; 2], sys_root: &Path) -> Result<(), DriverError> {
    if configs.iter().all(|c| c.identity.is_none()) {
        return Ok(());
    }
    let found = configs.map(|c| usb_identity(&c.device, sys_root));
    let names = configs.map(|c| c.device_name());
    check_pair_identity(
        [names[0].as_str(), names[1].as_str()],
        configs.map(|c| c.identity.as_ref()),
        [found[0].as_ref(), found[1].as_ref()],
    )
}

/// Open a side-by-side module: `config` is the device with its full frame size (twice one
/// camera's width). Its identity is checked as the left camera's.
pub fn open_v4l2_side_by_side(
    config: &CameraConfig,
    pairing: PairingConfig,
) -> Result<V4l2SideBySideCamera, DriverError> {
    pairing.validate()?;
    if !config.width.is_multiple_of(2) {
        return Err(DriverError::CameraSetting {
            setting: "size".into(),
            what: format!(
                "a side-by-side module needs an even width, not {}",
                config.width
            ),
        });
    }
    if let Some(want) = &config.identity {
        let found = usb_identity(&config.device, Path::new(SYS));
        check_pair_identity(
            [&config.device_name(), ""],
            [Some(want), None],
            [found.as_ref(), None],
        )?;
    }
    SideBySide::new(V4l2Source::open(config)?, pairing)
}

/// Open and start both cameras, then pair them. The right camera is started second, so a USB
/// bandwidth shortage (ENOSPC) is reported on it, with the hint to use MJPEG or a lower size.
/// The cameras' recorded identities are checked first: a left/right swap is refused.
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
                "left {} and right {} are the same device (a one-device stereo module is \
                 layout = \"side-by-side\")",
                left.device.display(),
                right.device.display()
            ),
        });
    }
    check_identities([left, right], Path::new(SYS))?;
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
    fn recorded_identities_are_checked_and_a_swap_refused() {
        use crate::camera::ExpectedIdentity;
        let root = tempfile::tempdir().unwrap();
        let dev = root.path().join("dev");
        let class = root.path().join("sys/class/video4linux");
        for (node, port) in [("video0", "1-2"), ("video2", "1-3")] {
            std::fs::create_dir_all(&dev).unwrap();
            std::fs::write(dev.join(node), b"").unwrap();
            let usb = root.path().join("sys/devices/usb1").join(port);
            let interface = usb.join(format!("{port}:1.0"));
            std::fs::create_dir_all(&interface).unwrap();
            std::fs::write(usb.join("idVendor"), "32e4").unwrap();
            std::fs::write(usb.join("idProduct"), "9750").unwrap();
            std::fs::create_dir_all(class.join(node)).unwrap();
            std::os::unix::fs::symlink(&interface, class.join(node).join("device")).unwrap();
        }
        let sys = root.path().join("sys");
        let cfg = |node: &str, port: &str| CameraConfig {
            identity: Some(ExpectedIdentity::UsbPort(port.into())),
            ..CameraConfig::new(dev.join(node))
        };
        check_identities([&cfg("video0", "1-2"), &cfg("video2", "1-3")], &sys).unwrap();
        // After a reboot video0 and video2 swapped: the rig's left camera is now video2.
        let e = check_identities([&cfg("video0", "1-3"), &cfg("video2", "1-2")], &sys)
            .unwrap_err()
            .to_string();
        assert!(e.contains("swapped"), "{e}");
        let e = check_identities([&cfg("video0", "1-9"), &cfg("video2", "1-3")], &sys)
            .unwrap_err()
            .to_string();
        assert!(e.contains("USB port 1-9") && e.contains("port 1-2"), "{e}");
    }

    #[test]
    fn the_same_device_twice_is_refused() {
        let c = CameraConfig::new("/dev/video0");
        let e = open_v4l2_stereo(&c, &c, PairingConfig::default())
            .err()
            .unwrap();
        assert!(e.to_string().contains("same device"), "{e}");
        assert!(e.to_string().contains("side-by-side"), "{e}");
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
