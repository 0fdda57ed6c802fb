//! `--record FILE.mcap` for the commands that open a rig: tap the opened hardware's arm,
//! cameras and tracker into a [`Recorder`] (see `hips_bin::record`), and close it at the end.

use std::path::Path;

use anyhow::Result;
use hips_bin::record::{msgs::Tf, RecordClock, RecordSetup, Recorder, BASE_FRAME};
use nalgebra::Translation3;

use super::hardware::{RigCameras, RigHardware, RigTracker};

/// Close a chunk once it passes this size (bytes); pairs close one anyway.
const CHUNK_BYTES: u64 = 1 << 20;

/// Start recording `hw` into `path`: every arm read, captured pair and tracker answer from now
/// on, and the nominal camera models. On a mock rig the log times are the simulated clock and
/// `/tf` also carries the simulator's truth tool and fiducial (`tool_truth`,
/// `fiducial_truth`).
pub fn attach(mut hw: RigHardware, path: &Path) -> Result<(RigHardware, Recorder)> {
    let chain = hw.kinematics.chain.clone();
    let joint_names = chain
        .joints()
        .iter()
        .map(|j| j.name().to_string())
        .collect();
    let (clock, extra_frames) = match &hw.truth {
        Some(t) => {
            let truth = t.clone();
            let frames: hips_bin::record::FrameSource = Box::new(move || {
                let Ok(flange) = truth.world_from_flange() else {
                    return Vec::new();
                };
                vec![
                    Tf {
                        parent: BASE_FRAME.into(),
                        child: "tool_truth".into(),
                        parent_from_child: flange,
                    },
                    Tf {
                        parent: BASE_FRAME.into(),
                        child: "fiducial_truth".into(),
                        parent_from_child: flange * Translation3::from(truth.fiducial_offset_m),
                    },
                ]
            });
            (RecordClock::Sim(t.clock.clone()), Some(frames))
        }
        None => (RecordClock::System, None),
    };
    let rec = Recorder::create(
        path,
        RecordSetup {
            joint_names,
            chains: vec![("nominal".into(), chain)],
            extra_frames,
            clock,
            image_size: [None, None],
            chunk_size: CHUNK_BYTES,
        },
    )?;
    rec.camera_models(&hw.nominal_models);
    hw.arm.inner_mut().recorder = Some(rec.clone());
    let cameras = hw.cameras;
    hw.cameras = RigCameras::Recorded(Box::new(cameras), rec.clone());
    let tracker = hw.tracker;
    hw.tracker = RigTracker::Recorded(Box::new(tracker), rec.clone());
    Ok((hw, rec))
}

/// [`attach`] when `path` is given.
pub fn attach_if(hw: RigHardware, path: Option<&Path>) -> Result<(RigHardware, Option<Recorder>)> {
    match path {
        Some(p) => {
            let (hw, rec) = attach(hw, p)?;
            Ok((hw, Some(rec)))
        }
        None => Ok((hw, None)),
    }
}

/// Finish a recording and say what it holds (stderr).
pub fn finish(rec: Option<Recorder>) -> Result<()> {
    if let Some(r) = rec {
        let s = r.finish()?;
        eprintln!("recorded {}: {}", s.path.display(), s.describe());
    }
    Ok(())
}

/// The cameras' own JPEG bytes of the last pair captured, where both sent JPEG: two V4L2
/// cameras in MJPEG, a replay of a raw recording (`[left, right]`, as
/// [`drivers::camera::RawImage::jpeg_bytes`] gives them). A side-by-side module's one JPEG
/// holds both images and is not passed on (its halves are recorded as PNG).
pub fn last_jpeg(cameras: &RigCameras) -> Option<[Vec<u8>; 2]> {
    match cameras {
        RigCameras::V4l2(c) => {
            let [l, r] = c.last_raw()?;
            match (l.jpeg_bytes()?, r.jpeg_bytes()?) {
                (Ok(l), Ok(r)) => Some([l.into_owned(), r.into_owned()]),
                (Err(e), _) | (_, Err(e)) => {
                    tracing::debug!("recording: the MJPEG pair goes in as PNG: {e}");
                    None
                }
            }
        }
        RigCameras::Replay(c) => c.last_jpeg().cloned(),
        RigCameras::Recorded(c, _) => last_jpeg(c),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use drivers::camera::{PairRecorder, PixelFormat, RawImage, ReplayCamera};
    use hips::hardware::{Frame, StereoCamera, StereoFrame};
    use hips::kinematics::Chain;
    use hips_bin::record::{RecordClock, RecordSetup, Recorder};
    use image::codecs::jpeg::JpegEncoder;
    use image::GrayImage;

    use super::RigCameras;

    fn jpeg_frame(seed: u32) -> (Frame, RawImage) {
        let img = GrayImage::from_fn(32, 24, |x, y| {
            image::Luma([((x * 7 + y * 3 + seed) % 256) as u8])
        });
        let mut data = Vec::new();
        JpegEncoder::new_with_quality(&mut data, 80)
            .encode(img.as_raw(), 32, 24, image::ExtendedColorType::L8)
            .unwrap();
        // As a UVC camera sends it: zero padding after EOI.
        data.extend_from_slice(&[0; 40]);
        let frame = Frame {
            image: img,
            timestamp: Duration::from_millis(u64::from(seed)),
            sequence: u64::from(seed),
        };
        let raw = RawImage {
            format: PixelFormat::Mjpeg,
            width: 32,
            height: 24,
            stride: 0,
            data,
        };
        (frame, raw)
    }

    /// A replay of a raw MJPEG recording, recorded: the images on the recording are the
    /// cameras' JPEG bytes (without the padding), format `jpeg`; a PNG replay gives PNG.
    #[test]
    fn mjpeg_cameras_are_recorded_as_their_own_jpeg() {
        let dir = tempfile::tempdir().unwrap();
        let replay = dir.path().join("replay");
        let mut pairs = PairRecorder::create(&replay).unwrap();
        let mut sent = Vec::new();
        for k in 0..2 {
            let (l, lr) = jpeg_frame(10 * k);
            let (r, rr) = jpeg_frame(10 * k + 5);
            pairs
                .record_raw(
                    &StereoFrame { left: l, right: r },
                    &[lr.clone(), rr.clone()],
                )
                .unwrap();
            sent.push([lr, rr]);
        }
        drop(pairs);
        let chain = Chain::paper_arm();
        let path = dir.path().join("run.mcap");
        let rec = Recorder::create(
            &path,
            RecordSetup {
                joint_names: chain
                    .joints()
                    .iter()
                    .map(|j| j.name().to_string())
                    .collect(),
                chains: vec![("nominal".into(), chain)],
                extra_frames: None,
                clock: RecordClock::System,
                image_size: [None, None],
                chunk_size: 1 << 20,
            },
        )
        .unwrap();
        let cam = RigCameras::Replay(Box::new(ReplayCamera::open(&replay).unwrap()));
        let mut cam = RigCameras::Recorded(Box::new(cam), rec.clone());
        for _ in 0..2 {
            cam.capture().unwrap();
        }
        rec.finish().unwrap();

        let bytes = std::fs::read(&path).unwrap();
        let mut images = Vec::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic.ends_with("/image_raw/compressed") {
                images.push((m.channel.topic.clone(), m.data.into_owned()));
            }
        }
        assert_eq!(images.len(), 4);
        let has = |data: &[u8], part: &[u8]| data.windows(part.len()).any(|w| w == part);
        for (i, (topic, data)) in images.iter().enumerate() {
            let side = usize::from(topic.starts_with("/right"));
            let jpeg = &sent[i / 2][side].data;
            let jpeg = &jpeg[..jpeg.len() - 40];
            assert!(has(data, b"jpeg\0") && !has(data, b"png\0"), "{topic}");
            // The whole JPEG, as the last field: the message ends with its bytes.
            assert!(data.ends_with(jpeg), "{topic}: not the camera's bytes");
        }
    }
}
