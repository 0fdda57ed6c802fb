//! `hips camera`: list V4L2 cameras, capture one stereo pair, record pairs for replay.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use drivers::camera::{
    exposure_from_ms, list_cameras, open_v4l2_stereo, parse_size, usb_controller, CameraConfig,
    CameraInfo, NegotiatedMode, PairRecorder, PairingConfig, PixelFormat, V4l2StereoCamera,
};
use hips::hardware::{Frame, StereoFrame};
use serde::Serialize;

/// `hips camera …`
#[derive(Debug, Args)]
pub struct CameraArgs {
    #[command(subcommand)]
    command: CameraCommand,
}

#[derive(Debug, Subcommand)]
enum CameraCommand {
    /// List the V4L2 video devices with their formats, sizes and frame rates.
    List(ListArgs),
    /// Capture one fresh stereo pair: left.png, right.png and capture.json in --out.
    Capture(CaptureArgs),
    /// Record --count stereo pairs into --out in the replay layout (index.jsonl + PNGs).
    Record(RecordArgs),
}

#[derive(Debug, Args)]
struct ListArgs {
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// How to open the two cameras.
#[derive(Debug, Args)]
struct StereoArgs {
    /// Left camera (camera 0): /dev/videoN or, better, /dev/v4l/by-id/…-video-index0.
    #[arg(long)]
    left: PathBuf,
    /// Right camera (camera 1).
    #[arg(long)]
    right: PathBuf,
    /// Pixel format: mjpeg (least USB bandwidth), yuyv or grey.
    #[arg(long, default_value = "mjpeg")]
    format: String,
    /// Image size WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480")]
    size: String,
    /// Frame rate (frames per second); the device default when left out.
    #[arg(long)]
    fps: Option<u32>,
    /// Manual exposure time (ms); automatic exposure is left on when left out.
    #[arg(long = "exposure-ms")]
    exposure_ms: Option<f64>,
    /// Analogue gain, in the camera's units (see `v4l2-ctl -l`).
    #[arg(long)]
    gain: Option<i64>,
    /// Largest accepted time between the two frames of a pair (ms).
    #[arg(long = "max-skew-ms", default_value_t = 20.0)]
    max_skew_ms: f64,
    /// How long to wait for any frame before a camera counts as stalled (ms).
    #[arg(long = "timeout-ms", default_value_t = 2000.0)]
    timeout_ms: f64,
}

#[derive(Debug, Args)]
struct CaptureArgs {
    #[command(flatten)]
    stereo: StereoArgs,
    /// Output folder (created); refuses one that already holds a capture.json.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct RecordArgs {
    #[command(flatten)]
    stereo: StereoArgs,
    /// Number of pairs to record.
    #[arg(long)]
    count: u64,
    /// Pause between pairs (ms).
    #[arg(long = "interval-ms", default_value_t = 0.0)]
    interval_ms: f64,
    /// Output folder (created); must not hold a recording already.
    #[arg(long)]
    out: PathBuf,
}

/// Run `hips camera …`.
pub fn run(args: CameraArgs) -> Result<()> {
    match args.command {
        CameraCommand::List(a) => list(a),
        CameraCommand::Capture(a) => capture(a),
        CameraCommand::Record(a) => record(a),
    }
}

fn positive_ms(name: &str, ms: f64) -> Result<Duration> {
    if !(0.0..=1e9).contains(&ms) {
        bail!("--{name} {ms} is not a non-negative, finite number of milliseconds");
    }
    Ok(Duration::from_secs_f64(ms / 1e3))
}

/// The two camera configurations and the pairing settings of the command line.
fn configs(a: &StereoArgs) -> Result<(CameraConfig, CameraConfig, PairingConfig)> {
    let format: PixelFormat = a.format.parse()?;
    let (width, height) = parse_size(&a.size)?;
    let exposure = a.exposure_ms.map(exposure_from_ms).transpose()?;
    let make = |device: &Path| CameraConfig {
        format,
        width,
        height,
        fps: a.fps,
        exposure,
        gain: a.gain,
        ..CameraConfig::new(device)
    };
    let left = make(&a.left);
    let right = make(&a.right);
    left.validate()?;
    let timeout = positive_ms("timeout-ms", a.timeout_ms)?;
    if timeout.is_zero() {
        bail!("--timeout-ms must be more than 0");
    }
    let pairing = PairingConfig {
        max_skew: positive_ms("max-skew-ms", a.max_skew_ms)?,
        frame_timeout: timeout,
        ..PairingConfig::default()
    };
    Ok((left, right, pairing))
}

fn open(a: &StereoArgs) -> Result<V4l2StereoCamera> {
    let (l, r, p) = configs(a)?;
    open_v4l2_stereo(&l, &r, p).context("opening the stereo cameras")
}

fn fps_text(f: f64) -> String {
    if (f - f.round()).abs() < 1e-6 {
        format!("{f:.0}")
    } else {
        format!("{f:.2}")
    }
}

/// The text `hips camera list` prints.
fn list_text(cams: &[CameraInfo]) -> String {
    let mut out = String::new();
    if cams.is_empty() {
        out.push_str(
            "No V4L2 video devices (/dev/video*) found. Plug in a USB camera; if one is plugged \
             in, check `dmesg` for uvcvideo messages.\n",
        );
        return out;
    }
    for c in cams {
        let _ = write!(out, "{}", c.path.display());
        if let Some(e) = &c.error {
            let _ = writeln!(out, "  cannot be queried: {e}");
            continue;
        }
        let _ = writeln!(out, "  {} ({}, {})", c.card, c.driver, c.bus);
        for link in &c.by_id {
            let _ = writeln!(out, "    by-id: {}", link.display());
        }
        if !c.capture {
            let _ = writeln!(
                out,
                "    not a video capture node (metadata); use the other node"
            );
            continue;
        }
        for f in &c.formats {
            let tag = f
                .decodable
                .as_deref()
                .map_or("not supported by hips".to_string(), |n| {
                    format!("--format {n}")
                });
            let _ = writeln!(out, "    {} {} ({tag})", f.fourcc, f.description);
            for s in &f.sizes {
                let rates = if !s.fps.is_empty() {
                    s.fps
                        .iter()
                        .map(|&r| fps_text(r))
                        .collect::<Vec<_>>()
                        .join(", ")
                        + " fps"
                } else if let Some((lo, hi)) = s.fps_range {
                    format!("{}..{} fps", fps_text(lo), fps_text(hi))
                } else {
                    "rate not reported".into()
                };
                let _ = writeln!(out, "      {}x{}: {rates}", s.width, s.height);
            }
            if let Some(r) = &f.size_range {
                let _ = writeln!(out, "      sizes {r}");
            }
        }
    }
    let capture: Vec<&CameraInfo> = cams.iter().filter(|c| c.capture).collect();
    for (i, a) in capture.iter().enumerate() {
        for b in &capture[i + 1..] {
            if let (Some(x), Some(y)) = (usb_controller(&a.bus), usb_controller(&b.bus)) {
                if x == y {
                    let _ = writeln!(
                        out,
                        "note: {} and {} share USB controller {x}: stream them with --format \
                         mjpeg (or a lower --size) so both fit its bandwidth.",
                        a.path.display(),
                        b.path.display()
                    );
                }
            }
        }
    }
    out
}

fn list(a: ListArgs) -> Result<()> {
    let cams = list_cameras();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&cams)?);
    } else {
        print!("{}", list_text(&cams));
    }
    Ok(())
}

/// What capture.json says about one camera and its frame.
#[derive(Debug, Serialize)]
struct FrameMeta {
    device: String,
    card: String,
    bus: String,
    format: String,
    width: u32,
    height: u32,
    fps: f64,
    exposure_ms: Option<f64>,
    gain: Option<i64>,
    image: String,
    timestamp_ns: u64,
    sequence: u64,
}

#[derive(Debug, Serialize)]
struct CaptureMeta {
    left: FrameMeta,
    right: FrameMeta,
    skew_ms: f64,
    left_counts: Counts,
    right_counts: Counts,
}

#[derive(Debug, Serialize)]
struct Counts {
    dropped: u64,
    stale: u64,
    unpaired: u64,
    corrupt: u64,
    reopened: u64,
}

impl From<drivers::camera::CameraCounts> for Counts {
    fn from(c: drivers::camera::CameraCounts) -> Self {
        Counts {
            dropped: c.dropped,
            stale: c.stale,
            unpaired: c.unpaired,
            corrupt: c.corrupt,
            reopened: c.reopened,
        }
    }
}

fn frame_meta(device: &str, mode: &NegotiatedMode, frame: &Frame, image: &str) -> FrameMeta {
    FrameMeta {
        device: device.to_string(),
        card: mode.card.clone(),
        bus: mode.bus.clone(),
        format: mode.format.name().to_string(),
        width: mode.width,
        height: mode.height,
        fps: 1.0 / mode.frame_interval.as_secs_f64(),
        exposure_ms: mode.exposure.map(|e| e.as_secs_f64() * 1e3),
        gain: mode.gain,
        image: image.to_string(),
        timestamp_ns: u64::try_from(frame.timestamp.as_nanos()).unwrap_or(u64::MAX),
        sequence: frame.sequence,
    }
}

fn capture(a: CaptureArgs) -> Result<()> {
    let meta_path = a.out.join("capture.json");
    if meta_path.exists() {
        bail!(
            "{} already exists; choose another --out or delete it",
            meta_path.display()
        );
    }
    let mut cam = open(&a.stereo)?;
    let pair: StereoFrame = cam.capture().context("capturing a stereo pair")?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    for (name, frame) in [("left.png", &pair.left), ("right.png", &pair.right)] {
        let path = a.out.join(name);
        frame
            .image
            .save(&path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let report = *cam.last_report();
    let meta = CaptureMeta {
        left: frame_meta(
            &cam.left().config().device_name(),
            cam.left().mode(),
            &pair.left,
            "left.png",
        ),
        right: frame_meta(
            &cam.right().config().device_name(),
            cam.right().mode(),
            &pair.right,
            "right.png",
        ),
        skew_ms: report.skew.as_secs_f64() * 1e3,
        left_counts: report.left.into(),
        right_counts: report.right.into(),
    };
    std::fs::write(&meta_path, serde_json::to_string_pretty(&meta)? + "\n")
        .with_context(|| format!("writing {}", meta_path.display()))?;
    println!(
        "captured a pair {}x{} (skew {:.1} ms) into {}",
        meta.left.width,
        meta.left.height,
        meta.skew_ms,
        a.out.display()
    );
    Ok(())
}

fn record(a: RecordArgs) -> Result<()> {
    if a.count == 0 {
        bail!("--count must be at least 1");
    }
    let pause = positive_ms("interval-ms", a.interval_ms)?;
    let mut cam = open(&a.stereo)?;
    let mut rec = PairRecorder::create(&a.out)?;
    let bar = indicatif::ProgressBar::new(a.count);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} pairs {elapsed} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    for _ in 0..a.count {
        let pair = cam.capture().with_context(|| {
            format!(
                "after {} of {} pairs (those are kept in {})",
                rec.count(),
                a.count,
                a.out.display()
            )
        })?;
        rec.record(&pair)?;
        let r = cam.total_report();
        bar.set_message(format!(
            "dropped {}/{} skew {:.1} ms",
            r.left.dropped,
            r.right.dropped,
            r.skew.as_secs_f64() * 1e3
        ));
        bar.inc(1);
        if !pause.is_zero() {
            std::thread::sleep(pause);
        }
    }
    bar.finish();
    let r = cam.total_report();
    println!(
        "recorded {} pairs into {} (frames dropped: left {}, right {}; reopened: left {}, right {})",
        rec.count(),
        a.out.display(),
        r.left.dropped,
        r.right.dropped,
        r.left.reopened,
        r.right.reopened
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use drivers::camera::{FormatInfo, SizeInfo};

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(subcommand)]
        command: CameraCommand,
    }

    fn stereo(cmd: &[&str]) -> StereoArgs {
        let mut argv = vec!["hips"];
        argv.extend_from_slice(cmd);
        match Cli::try_parse_from(argv).unwrap().command {
            CameraCommand::Capture(c) => c.stereo,
            CameraCommand::Record(r) => r.stereo,
            CameraCommand::List(_) => panic!("list has no cameras"),
        }
    }

    #[test]
    fn command_line_becomes_camera_configs() {
        let a = stereo(&[
            "capture",
            "--left",
            "/dev/video0",
            "--right",
            "/dev/video2",
            "--format",
            "yuyv",
            "--size",
            "1280x720",
            "--fps",
            "15",
            "--exposure-ms",
            "8",
            "--gain",
            "40",
            "--out",
            "x",
        ]);
        let (l, r, p) = configs(&a).unwrap();
        assert_eq!(l.device, PathBuf::from("/dev/video0"));
        assert_eq!(r.device, PathBuf::from("/dev/video2"));
        assert_eq!(
            (l.format, l.width, l.height, l.fps),
            (PixelFormat::Yuyv, 1280, 720, Some(15))
        );
        assert_eq!(r.exposure, Some(Duration::from_millis(8)));
        assert_eq!(r.gain, Some(40));
        assert_eq!(p.max_skew, Duration::from_millis(20));
        assert_eq!(p.frame_timeout, Duration::from_secs(2));
    }

    #[test]
    fn bad_values_are_refused_with_the_option_named() {
        let base = [
            "record", "--left", "a", "--right", "b", "--count", "2", "--out", "x",
        ];
        let with = |extra: &[&str]| {
            let mut v = base.to_vec();
            v.extend_from_slice(extra);
            configs(&stereo(&v)).map(|_| ()).unwrap_err().to_string()
        };
        assert!(with(&["--format", "h264"]).contains("h264"));
        assert!(with(&["--size", "640"]).contains("640"));
        assert!(with(&["--exposure-ms", "NaN"]).contains("exposure"));
        assert!(with(&["--max-skew-ms=-1"]).contains("max-skew-ms"));
        assert!(with(&["--timeout-ms", "0"]).contains("timeout-ms"));
    }

    #[test]
    fn no_devices_says_so() {
        let t = list_text(&[]);
        assert!(t.starts_with("No V4L2 video devices"), "{t}");
    }

    fn cam(path: &str, bus: &str, capture: bool) -> CameraInfo {
        CameraInfo {
            path: PathBuf::from(path),
            by_id: vec![PathBuf::from(format!("/dev/v4l/by-id/usb-Cam-{path}"))],
            driver: "uvcvideo".into(),
            card: "HD Webcam".into(),
            bus: bus.into(),
            capture,
            formats: if capture {
                vec![FormatInfo {
                    fourcc: "MJPG".into(),
                    description: "Motion-JPEG".into(),
                    decodable: Some("mjpeg".into()),
                    sizes: vec![SizeInfo {
                        width: 640,
                        height: 480,
                        fps: vec![30.0, 7.5],
                        fps_range: None,
                    }],
                    size_range: None,
                }]
            } else {
                vec![]
            },
            error: None,
        }
    }

    #[test]
    fn listing_shows_formats_sizes_rates_and_shared_buses() {
        let t = list_text(&[
            cam("/dev/video0", "usb-0000:00:14.0-1", true),
            cam("/dev/video1", "usb-0000:00:14.0-1", false),
            cam("/dev/video2", "usb-0000:00:14.0-2", true),
        ]);
        assert!(
            t.contains("/dev/video0  HD Webcam (uvcvideo, usb-0000:00:14.0-1)"),
            "{t}"
        );
        assert!(t.contains("MJPG Motion-JPEG (--format mjpeg)"), "{t}");
        assert!(t.contains("640x480: 30, 7.50 fps"), "{t}");
        assert!(
            t.contains("by-id: /dev/v4l/by-id/usb-Cam-/dev/video0"),
            "{t}"
        );
        assert!(
            t.contains("/dev/video1") && t.contains("not a video capture node"),
            "{t}"
        );
        assert!(
            t.contains("note: /dev/video0 and /dev/video2 share USB controller 0000:00:14.0"),
            "{t}"
        );
        assert!(!t.contains("/dev/video1 and"), "{t}");
    }
}
