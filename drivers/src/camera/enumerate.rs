//! Listing the V4L2 devices of this machine, with their formats, sizes and frame rates.

use std::path::{Path, PathBuf};

use serde::Serialize;
use v4l::frameinterval::FrameIntervalEnum;
use v4l::framesize::FrameSizeEnum;
use v4l::video::Capture;
use v4l::Device;

use super::{hint_for_os_error, usb_identity, PixelFormat, UsbIdentity};

/// One frame size of a format, with its frame rates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SizeInfo {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Discrete frame rates (frames per second), fastest first; empty when the device
    /// reports a continuous range (see `fps_range`).
    pub fps: Vec<f64>,
    /// (slowest, fastest) frame rate of a continuous range.
    pub fps_range: Option<(f64, f64)>,
}

/// One pixel format a device offers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FormatInfo {
    /// The four-character code, e.g. `MJPG`.
    pub fourcc: String,
    /// The driver's description, e.g. `Motion-JPEG`.
    pub description: String,
    /// The format as this driver names it, `None` when it cannot decode it.
    pub decodable: Option<String>,
    /// Discrete sizes.
    pub sizes: Vec<SizeInfo>,
    /// A continuous/stepwise size range, as text (`min WxH .. max WxH step w/h`).
    pub size_range: Option<String>,
}

/// One `/dev/video*` node.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraInfo {
    /// The node, e.g. `/dev/video0`.
    pub path: PathBuf,
    /// Links to it under `/dev/v4l/by-id/` (stable per camera model and serial number).
    pub by_id: Vec<PathBuf>,
    /// Links to it under `/dev/v4l/by-path/` (stable per USB port: the way to tell apart two
    /// identical cameras without serial numbers).
    pub by_path: Vec<PathBuf>,
    /// The USB vendor/product, serial number and port path, when it is a USB camera.
    pub usb: Option<UsbIdentity>,
    /// Driver name (e.g. `uvcvideo`).
    pub driver: String,
    /// Card (product) name.
    pub card: String,
    /// Bus info; two cameras on the same USB controller share its bandwidth.
    pub bus: String,
    /// Whether this is a video capture node (many cameras also create a metadata node).
    pub capture: bool,
    /// The formats offered (empty for non-capture nodes).
    pub formats: Vec<FormatInfo>,
    /// Why the node could not be queried, with a hint.
    pub error: Option<String>,
}

/// Whether a file name is `videoN`.
pub fn is_video_node_name(name: &str) -> bool {
    name.strip_prefix("video")
        .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

fn node_number(path: &Path) -> u64 {
    path.file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.strip_prefix("video"))
        .and_then(|n| n.parse().ok())
        .unwrap_or(u64::MAX)
}

/// The `/dev/videoN` nodes of `dev_dir` (normally `/dev`), in numeric order.
pub fn video_nodes(dev_dir: &Path) -> Vec<PathBuf> {
    let mut nodes: Vec<PathBuf> = std::fs::read_dir(dev_dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_name().to_str().is_some_and(is_video_node_name))
        .map(|e| e.path())
        .collect();
    nodes.sort_by_key(|p| node_number(p));
    nodes
}

/// Links in `by_id_dir` that resolve to `node`.
pub fn links_to(node: &Path, by_id_dir: &Path) -> Vec<PathBuf> {
    let Ok(target) = std::fs::canonicalize(node) else {
        return Vec::new();
    };
    let mut links: Vec<PathBuf> = std::fs::read_dir(by_id_dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| std::fs::canonicalize(p).is_ok_and(|t| t == target))
        .collect();
    links.sort();
    links
}

fn fps_of(num: u32, den: u32) -> Option<f64> {
    (num > 0).then(|| f64::from(den) / f64::from(num))
}

fn sizes_of(dev: &Device, fourcc: v4l::FourCC) -> (Vec<SizeInfo>, Option<String>) {
    let mut sizes = Vec::new();
    let mut range = None;
    for fs in dev.enum_framesizes(fourcc).unwrap_or_default() {
        match fs.size {
            FrameSizeEnum::Discrete(d) => {
                let mut fps = Vec::new();
                let mut fps_range = None;
                for iv in dev
                    .enum_frameintervals(fourcc, d.width, d.height)
                    .unwrap_or_default()
                {
                    match iv.interval {
                        FrameIntervalEnum::Discrete(f) => {
                            fps.extend(fps_of(f.numerator, f.denominator))
                        }
                        FrameIntervalEnum::Stepwise(s) => {
                            if let (Some(slow), Some(fast)) = (
                                fps_of(s.max.numerator, s.max.denominator),
                                fps_of(s.min.numerator, s.min.denominator),
                            ) {
                                fps_range = Some((slow, fast));
                            }
                        }
                    }
                }
                fps.sort_by(|a, b| b.total_cmp(a));
                sizes.push(SizeInfo {
                    width: d.width,
                    height: d.height,
                    fps,
                    fps_range,
                });
            }
            FrameSizeEnum::Stepwise(s) => {
                range = Some(format!(
                    "{}x{} .. {}x{} step {}/{}",
                    s.min_width,
                    s.min_height,
                    s.max_width,
                    s.max_height,
                    s.step_width,
                    s.step_height
                ));
            }
        }
    }
    (sizes, range)
}

/// Query one node. Never fails: a node that cannot be opened is listed with its error.
pub fn describe(path: &Path) -> CameraInfo {
    let mut info = CameraInfo {
        path: path.to_path_buf(),
        by_id: links_to(path, Path::new("/dev/v4l/by-id")),
        by_path: links_to(path, Path::new("/dev/v4l/by-path")),
        usb: usb_identity(path, Path::new("/sys")),
        driver: String::new(),
        card: String::new(),
        bus: String::new(),
        capture: false,
        formats: Vec::new(),
        error: None,
    };
    let fail = |what: &str, e: std::io::Error| {
        let hint = hint_for_os_error(e.raw_os_error(), what);
        format!("{what}: {e}. {hint}")
            .trim_end_matches([' ', '.'])
            .to_string()
    };
    let dev = match Device::with_path(path) {
        Ok(d) => d,
        Err(e) => {
            info.error = Some(fail("open", e));
            return info;
        }
    };
    let caps = match dev.query_caps() {
        Ok(c) => c,
        Err(e) => {
            info.error = Some(fail("query capabilities", e));
            return info;
        }
    };
    info.driver = caps.driver;
    info.card = caps.card;
    info.bus = caps.bus;
    info.capture = caps
        .capabilities
        .contains(v4l::capability::Flags::VIDEO_CAPTURE);
    if !info.capture {
        return info;
    }
    for f in dev.enum_formats().unwrap_or_default() {
        let (sizes, size_range) = sizes_of(&dev, f.fourcc);
        info.formats.push(FormatInfo {
            fourcc: f.fourcc.str().unwrap_or("????").to_string(),
            description: f.description,
            decodable: PixelFormat::from_fourcc(f.fourcc.repr).map(|p| p.name().to_string()),
            sizes,
            size_range,
        });
    }
    info
}

/// The USB host controller of a V4L2 bus string (`usb-0000:00:14.0-2` → `0000:00:14.0`).
/// Cameras on the same controller share its bandwidth, whatever port or hub they are on.
pub fn usb_controller(bus: &str) -> Option<&str> {
    let rest = bus.strip_prefix("usb-")?;
    let (controller, _port) = rest.rsplit_once('-')?;
    (!controller.is_empty()).then_some(controller)
}

/// Pairs of capture nodes (indices into `cams`) that cannot be told apart by id: the same
/// USB vendor and product and no (or equal) serial numbers. Their by-id links collide, so a
/// rig must name them by path (`/dev/v4l/by-path/…`) and record their USB port.
pub fn indistinguishable_pairs(cams: &[CameraInfo]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (i, a) in cams.iter().enumerate() {
        for (j, b) in cams.iter().enumerate().skip(i + 1) {
            if let (true, true, Some(x), Some(y)) = (a.capture, b.capture, &a.usb, &b.usb) {
                if x.indistinguishable_from(y) && x.port != y.port {
                    out.push((i, j));
                }
            }
        }
    }
    out
}

/// Every `/dev/videoN` of this machine, described. Empty when there is none.
pub fn list_cameras() -> Vec<CameraInfo> {
    video_nodes(Path::new("/dev"))
        .iter()
        .map(|p| describe(p))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_video_n_names_are_nodes() {
        assert!(is_video_node_name("video0"));
        assert!(is_video_node_name("video12"));
        for n in ["video", "videox", "video-1", "vbi0", "media0", "video0a"] {
            assert!(!is_video_node_name(n), "{n}");
        }
    }

    #[test]
    fn nodes_are_found_in_numeric_order_and_links_resolved() {
        let dir = tempfile::tempdir().unwrap();
        for n in ["video10", "video2", "video0", "media0", "videoX"] {
            std::fs::write(dir.path().join(n), b"").unwrap();
        }
        let nodes = video_nodes(dir.path());
        let names: Vec<_> = nodes
            .iter()
            .map(|p| p.file_name().unwrap().to_str().unwrap())
            .collect();
        assert_eq!(names, vec!["video0", "video2", "video10"]);

        let by_id = dir.path().join("by-id");
        std::fs::create_dir(&by_id).unwrap();
        std::os::unix::fs::symlink(
            dir.path().join("video2"),
            by_id.join("usb-Cam_A-video-index0"),
        )
        .unwrap();
        std::os::unix::fs::symlink(
            dir.path().join("video0"),
            by_id.join("usb-Cam_B-video-index0"),
        )
        .unwrap();
        let links = links_to(&dir.path().join("video2"), &by_id);
        assert_eq!(links, vec![by_id.join("usb-Cam_A-video-index0")]);
    }

    #[test]
    fn a_missing_node_is_described_with_its_error() {
        let info = describe(Path::new("/dev/hips-no-such-video7"));
        assert!(!info.capture);
        let e = info.error.unwrap();
        assert!(e.contains("open") && e.contains("by-id"), "{e}");
    }

    fn usb_cam(port: &str, serial: Option<&str>, capture: bool) -> CameraInfo {
        let mut c = describe(Path::new("/dev/hips-no-such-video7"));
        c.capture = capture;
        c.usb = Some(UsbIdentity {
            vendor_id: "32e4".into(),
            product_id: "9750".into(),
            serial: serial.map(String::from),
            port: port.into(),
        });
        c
    }

    #[test]
    fn identical_cameras_without_serials_are_found() {
        let cams = [
            usb_cam("1-2", None, true),
            usb_cam("1-2", None, false), // the metadata node of the same camera
            usb_cam("1-3", None, true),
            usb_cam("1-4", Some("S1"), true),
            usb_cam("1-5", Some("S2"), true),
        ];
        assert_eq!(indistinguishable_pairs(&cams), vec![(0, 2)]);
    }

    #[test]
    fn usb_controller_of_bus_info() {
        assert_eq!(usb_controller("usb-0000:00:14.0-2"), Some("0000:00:14.0"));
        assert_eq!(usb_controller("usb-0000:00:14.0-2.1"), Some("0000:00:14.0"));
        assert_eq!(
            usb_controller("usb-xhci-hcd.1.auto-1"),
            Some("xhci-hcd.1.auto")
        );
        assert_eq!(usb_controller("platform:vivid-000"), None);
    }

    #[test]
    fn frame_rate_of_an_interval() {
        assert_eq!(fps_of(1, 30), Some(30.0));
        assert_eq!(fps_of(0, 30), None);
    }
}
