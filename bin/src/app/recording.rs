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
    hw.arm.recorder = Some(rec.clone());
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
