//! Tests of [`super::StereoPair`] on scripted sources: skew, stale buffers, freshness by
//! sequence number, drops, stalls, unplugs, corrupt frames and settling.

use std::time::Duration;

use proptest::prelude::*;

use super::scripted::{frame_at, stream, ScriptClock, ScriptEvent, ScriptedSource};
use super::{PairingConfig, Settle, StereoPair};
use crate::DriverError;

const L: u8 = 1;
const R: u8 = 2;

fn ms(v: f64) -> Duration {
    Duration::from_secs_f64(v / 1e3)
}

fn config() -> PairingConfig {
    PairingConfig {
        max_skew: ms(10.0),
        frame_timeout: ms(100.0),
        pair_window: ms(500.0),
        max_reopen_attempts: 3,
        reopen_delay: Duration::ZERO,
        max_corrupt_in_row: 2,
        reopen_on_stall: false,
        settle: Settle::Off,
    }
}

fn pair(
    clock: &ScriptClock,
    left: Vec<ScriptEvent>,
    right: Vec<ScriptEvent>,
) -> StereoPair<ScriptedSource, ScriptedSource> {
    StereoPair::new(
        ScriptedSource::new("/dev/left", clock, left),
        ScriptedSource::new("/dev/right", clock, right),
        config(),
    )
    .unwrap()
}

fn t_ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

#[test]
fn pairs_the_first_frames_within_skew() {
    let clock = ScriptClock::at(ms(90.0));
    let mut cam = pair(
        &clock,
        stream(100.0, 33.3, 0, 5, L),
        stream(104.0, 33.3, 50, 5, R),
    );
    let p = cam.capture().unwrap();
    assert!(close(t_ms(p.left.timestamp), 100.0));
    assert!(close(t_ms(p.right.timestamp), 104.0));
    assert_eq!((p.left.sequence, p.right.sequence), (0, 50));
    // The decoded images are the scripted frames: pixel 0 = sequence, pixel 1 = side tag.
    assert_eq!(p.left.image.as_raw(), &vec![0, L]);
    assert_eq!(p.right.image.as_raw(), &vec![50, R]);
    assert!(close(t_ms(cam.last_report().skew), 4.0));
    assert_eq!(cam.last_report().left, Default::default());
}

#[test]
fn stale_buffers_from_before_the_request_are_flushed() {
    // Frames 100..=233 ms were queued while the arm moved; the request is at 240 ms.
    let clock = ScriptClock::at(ms(240.0));
    let mut cam = pair(
        &clock,
        stream(100.0, 33.3, 0, 8, L),
        stream(102.0, 33.3, 0, 8, R),
    );
    let p = cam.capture().unwrap();
    assert!(t_ms(p.left.timestamp) >= 240.0 && t_ms(p.right.timestamp) >= 240.0);
    assert_eq!(p.left.sequence, 5);
    assert_eq!(p.right.sequence, 5);
    let r = cam.last_report();
    assert_eq!((r.left.stale, r.right.stale), (5, 5));
    assert_eq!(r.left.dropped, 0);
}

#[test]
fn a_frame_timestamped_after_the_request_but_exposed_before_is_stale() {
    // Frame 0 (timestamp 105 ms) had not arrived at the 100 ms request, but within a margin of
    // 2 frames (exposure + latency) it may have been exposed before it: frames 0 and 1 are
    // stale by sequence number although timestamped after the request.
    let clock = ScriptClock::at(ms(100.0));
    let left =
        ScriptedSource::new("/dev/left", &clock, stream(105.0, 33.3, 0, 5, L)).with_margin(2);
    let right = ScriptedSource::new("/dev/right", &clock, stream(171.0, 33.3, 0, 3, R));
    let mut cam = StereoPair::new(left, right, config()).unwrap();
    let p = cam.capture().unwrap();
    assert_eq!(p.left.sequence, 2);
    assert_eq!(cam.last_report().left.stale, 2);
    assert_eq!(cam.last_report().right.stale, 0);
}

#[test]
fn the_margin_counts_from_the_newest_frame_received_at_the_request() {
    // At 240 ms frames 0..=4 have arrived (the newest is 4); with a margin of 3 frames the
    // first fresh one is 8, although 5..=7 are timestamped after the request.
    let clock = ScriptClock::at(ms(240.0));
    let left =
        ScriptedSource::new("/dev/left", &clock, stream(100.0, 33.3, 0, 12, L)).with_margin(3);
    let right =
        ScriptedSource::new("/dev/right", &clock, stream(102.0, 33.3, 0, 12, R)).with_margin(3);
    let mut cam = StereoPair::new(left, right, config()).unwrap();
    let p = cam.capture().unwrap();
    assert_eq!((p.left.sequence, p.right.sequence), (8, 8));
    assert_eq!(cam.last_report().left.stale, 8);
}

#[test]
fn a_stalled_camera_is_closed_and_reopened_like_an_unplugged_one() {
    // The right camera stops (a USB error that never becomes ENODEV); a reopen revives it and
    // its sequence numbers start again.
    let clock = ScriptClock::at(ms(0.0));
    let mut right = vec![frame_at(12.0, 40, R), ScriptEvent::Stall];
    right.extend(stream(202.0, 33.3, 0, 3, R));
    let cfg = PairingConfig {
        reopen_on_stall: true,
        ..config()
    };
    let mut cam = StereoPair::new(
        ScriptedSource::new("/dev/left", &clock, stream(100.0, 33.3, 0, 8, L)),
        ScriptedSource::new("/dev/right", &clock, right),
        cfg,
    )
    .unwrap();
    let p = cam.capture().unwrap();
    assert_eq!(p.right.sequence, 0, "a frame of the reopened stream");
    assert!(close(t_ms(p.right.timestamp), 202.0));
    assert_eq!(cam.last_report().right.reopened, 1);
    assert_eq!(cam.right().reopen_calls, 1);
}

#[test]
fn a_camera_stalled_for_good_is_reported_after_the_reopens() {
    let clock = ScriptClock::at(ms(0.0));
    let cfg = PairingConfig {
        reopen_on_stall: true,
        ..config()
    };
    let mut cam = StereoPair::new(
        ScriptedSource::new("/dev/left", &clock, stream(10.0, 33.3, 0, 3, L)),
        ScriptedSource::new("/dev/right", &clock, vec![]),
        cfg,
    )
    .unwrap();
    let e = cam.capture().unwrap_err();
    assert!(
        matches!(&e, DriverError::CameraStalled { device, .. } if device == "/dev/right"),
        "{e}"
    );
    assert_eq!(cam.right().reopen_calls, 3);
}

#[test]
fn the_default_gives_a_replug_at_least_ten_seconds() {
    let d = PairingConfig::default();
    assert!(d.reopen_delay * d.max_reopen_attempts >= Duration::from_secs(10));
    assert!(d.reopen_on_stall);
}

/// Frames whose brightness (both pixels) follows `levels`, every 33.3 ms from `start_ms`.
fn brightness_stream(start_ms: f64, levels: &[u8]) -> Vec<ScriptEvent> {
    levels
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let mut e = frame_at(start_ms + 33.3 * i as f64, i as u64, 0);
            if let ScriptEvent::Frame { frame, .. } = &mut e {
                frame.raw.data = vec![v, v];
            }
            e
        })
        .collect()
}

#[test]
fn the_first_pair_waits_until_auto_exposure_has_settled() {
    let clock = ScriptClock::at(ms(0.0));
    let ramp = [10, 40, 80, 110, 120, 121, 120, 120, 120, 120, 120, 120];
    let cfg = PairingConfig {
        settle: Settle::Brightness {
            tolerance: 1.0,
            window: 3,
            max_frames: 50,
        },
        ..config()
    };
    let mut cam = StereoPair::new(
        ScriptedSource::new("/dev/left", &clock, brightness_stream(10.0, &ramp)),
        ScriptedSource::new("/dev/right", &clock, brightness_stream(12.0, &ramp)),
        cfg,
    )
    .unwrap();
    let p = cam.capture().unwrap();
    // Settled at frame 6 (frames 4..=6 read 120, 121, 120: a spread of 1): the pair is after it.
    assert!(p.left.sequence > 6, "{}", p.left.sequence);
    assert_eq!(p.left.image.as_raw(), &vec![120, 120]);
    assert_eq!(cam.last_report().left.settling, 7);
    // The next capture does not settle again.
    let q = cam.capture().unwrap();
    assert_eq!(cam.last_report().left.settling, 0);
    assert!(q.left.sequence > p.left.sequence);
}

#[test]
fn settling_by_a_fixed_number_of_frames_and_giving_up_on_flicker() {
    let clock = ScriptClock::at(ms(0.0));
    let cfg = PairingConfig {
        settle: Settle::Frames(4),
        ..config()
    };
    let mut cam = StereoPair::new(
        ScriptedSource::new("/dev/left", &clock, stream(10.0, 33.3, 0, 12, L)),
        ScriptedSource::new("/dev/right", &clock, stream(12.0, 33.3, 0, 12, R)),
        cfg,
    )
    .unwrap();
    let p = cam.capture().unwrap();
    assert!(p.left.sequence >= 5 && p.right.sequence >= 5);
    assert_eq!(cam.last_report().right.settling, 5);

    let flicker: Vec<u8> = (0..40u32)
        .map(|i| if i.is_multiple_of(2) { 90 } else { 130 })
        .collect();
    let cfg = PairingConfig {
        settle: Settle::Brightness {
            tolerance: 2.0,
            window: 4,
            max_frames: 20,
        },
        ..config()
    };
    let mut cam = StereoPair::new(
        ScriptedSource::new("/dev/left", &clock, brightness_stream(2000.0, &flicker)),
        ScriptedSource::new("/dev/right", &clock, brightness_stream(2002.0, &flicker)),
        cfg,
    )
    .unwrap();
    let e = cam.capture().unwrap_err();
    assert!(
        matches!(e, DriverError::CameraNotSettled { frames: 20, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("power_line_hz"), "{e}");
}

#[test]
fn a_reopen_during_pairing_settles_again_and_pairs_afresh() {
    let clock = ScriptClock::at(ms(0.0));
    // Two frames settle the left camera; it is unplugged during the first pairing and its new
    // stream (2 ms after a right frame) ramps up again.
    let mut left = brightness_stream(10.0, &[100, 100]);
    left.push(ScriptEvent::Unplug { failed_reopens: 0 });
    let restart = 12.0 + 33.3 * 15.0 + 2.0;
    left.extend(brightness_stream(
        restart,
        &[20, 60, 100, 100, 100, 100, 100, 100, 100, 100],
    ));
    let right = brightness_stream(12.0, &[100; 40]);
    let cfg = PairingConfig {
        settle: Settle::Brightness {
            tolerance: 1.0,
            window: 2,
            max_frames: 50,
        },
        ..config()
    };
    let mut cam = StereoPair::new(
        ScriptedSource::new("/dev/left", &clock, left),
        ScriptedSource::new("/dev/right", &clock, right),
        cfg,
    )
    .unwrap();
    let p = cam.capture().unwrap();
    // The first pairing got the new stream's first frame (20): it is discarded, the camera
    // settles again (60, 100, 100) and the pair comes after that, never from the ramp.
    assert_eq!(p.left.image.as_raw(), &vec![100, 100]);
    assert!(
        t_ms(p.left.timestamp) > restart + 3.0 * 33.3,
        "{:?}",
        p.left.timestamp
    );
    assert_eq!(cam.last_report().left.reopened, 1);
}

#[test]
fn consecutive_captures_never_reuse_frames_of_an_earlier_pose() {
    let clock = ScriptClock::at(ms(0.0));
    let mut cam = pair(
        &clock,
        stream(10.0, 33.3, 0, 40, L),
        stream(12.0, 33.3, 0, 40, R),
    );
    let first = cam.capture().unwrap();
    assert_eq!(first.left.sequence, 0);
    // The arm moves for 400 ms; the cameras keep streaming into their buffers.
    clock.advance_to(ms(420.0));
    let second = cam.capture().unwrap();
    assert!(t_ms(second.left.timestamp) >= 420.0);
    assert!(t_ms(second.right.timestamp) >= 420.0);
    assert_eq!(second.left.sequence, 13);
}

#[test]
fn frames_too_far_apart_are_dropped_until_a_pair_fits() {
    // Left at 100, 133, 166, 200; right at 120, 150, 198: only (200, 198) is within 10 ms.
    let clock = ScriptClock::at(ms(50.0));
    let left = vec![
        frame_at(100.0, 0, L),
        frame_at(133.0, 1, L),
        frame_at(166.0, 2, L),
        frame_at(200.0, 3, L),
    ];
    let right = vec![
        frame_at(120.0, 0, R),
        frame_at(150.0, 1, R),
        frame_at(198.0, 2, R),
    ];
    let mut cam = pair(&clock, left, right);
    let p = cam.capture().unwrap();
    assert_eq!((p.left.sequence, p.right.sequence), (3, 2));
    let r = cam.last_report();
    assert_eq!((r.left.unpaired, r.right.unpaired), (3, 2));
    assert!(close(t_ms(r.skew), 2.0));
}

#[test]
fn a_constant_offset_beyond_the_skew_gives_up_within_the_window() {
    let clock = ScriptClock::at(ms(0.0));
    // 15 ms apart forever (well, for 2 s of frames); window is 500 ms.
    let mut cam = pair(
        &clock,
        stream(10.0, 30.0, 0, 70, L),
        stream(25.0, 30.0, 0, 70, R),
    );
    let e = cam.capture().unwrap_err();
    match &e {
        DriverError::NoStereoPair {
            best_skew,
            left,
            right,
            ..
        } => {
            assert_eq!(best_skew, "15.0 ms");
            assert_eq!((left.as_str(), right.as_str()), ("/dev/left", "/dev/right"));
        }
        other => panic!("expected NoStereoPair, got {other}"),
    }
    assert!(e.to_string().contains("frame rate"), "{e}");
    // It stopped near the window, not at the end of the script.
    assert!(t_ms(clock.now()) < 600.0, "{:?}", clock.now());
}

#[test]
fn sequence_gaps_are_counted_as_drops() {
    let clock = ScriptClock::at(ms(0.0));
    // Left: 0, 1, then 4 (2 dropped); right 10 ms late each time so left frames go unpaired
    // until left's fourth frame meets right.
    let left = vec![
        frame_at(10.0, 0, L),
        frame_at(43.0, 1, L),
        frame_at(143.0, 4, L),
    ];
    let right = vec![frame_at(140.0, 7, R), frame_at(173.0, 9, R)];
    let mut cam = pair(&clock, left, right);
    let p = cam.capture().unwrap();
    assert_eq!((p.left.sequence, p.right.sequence), (4, 7));
    let r = cam.last_report();
    assert_eq!(r.left.dropped, 2);
    assert_eq!(r.right.dropped, 0);
    assert_eq!(r.left.unpaired, 2);
}

#[test]
fn drops_are_summed_over_calls_but_idle_gaps_are_not_drops() {
    let clock = ScriptClock::at(ms(0.0));
    let left = vec![
        frame_at(10.0, 0, L),
        frame_at(43.0, 1, L),
        frame_at(500.0, 20, L),
    ];
    let right = vec![frame_at(12.0, 0, R), frame_at(502.0, 15, R)];
    let mut cam = pair(&clock, left, right);
    cam.capture().unwrap();
    clock.advance_to(ms(450.0));
    let p = cam.capture().unwrap();
    assert_eq!((p.left.sequence, p.right.sequence), (20, 15));
    // Left frame 1 was read in the second call (stale); 1 -> 20 is a gap inside that call.
    let r = cam.last_report();
    assert_eq!(r.left.stale, 1);
    assert_eq!(r.left.dropped, 18);
    assert_eq!(r.right.dropped, 0, "right's gap 0 -> 15 spans two calls");
    assert_eq!(cam.total_report().left.dropped, 18);
}

#[test]
fn a_stalled_camera_times_out_naming_it() {
    let clock = ScriptClock::at(ms(0.0));
    let mut cam = pair(
        &clock,
        stream(10.0, 33.3, 0, 3, L),
        vec![ScriptEvent::Stall],
    );
    match cam.capture().unwrap_err() {
        DriverError::CameraStalled {
            device, waited_ms, ..
        } => {
            assert_eq!(device, "/dev/right");
            assert!(close(waited_ms, 100.0));
        }
        other => panic!("expected CameraStalled, got {other}"),
    }
}

#[test]
fn an_unplugged_camera_is_reopened_and_capture_goes_on() {
    let clock = ScriptClock::at(ms(0.0));
    let mut left = vec![
        frame_at(10.0, 5, L),
        ScriptEvent::Unplug { failed_reopens: 2 },
    ];
    // After the reopen the sequence restarts at 0 (not a drop).
    left.extend(stream(300.0, 33.3, 0, 3, L));
    let right = vec![frame_at(30.0, 0, R), frame_at(302.0, 9, R)];
    let mut cam = pair(&clock, left, right);
    let p = cam.capture().unwrap();
    assert_eq!((p.left.sequence, p.right.sequence), (0, 9));
    let r = cam.last_report();
    assert_eq!(r.left.reopened, 1);
    assert_eq!(r.left.dropped, 0);
    assert_eq!(cam.left().reopen_calls, 3);
}

#[test]
fn reopening_gives_up_after_the_allowed_attempts() {
    let clock = ScriptClock::at(ms(0.0));
    let left = vec![ScriptEvent::Unplug { failed_reopens: 10 }];
    let mut cam = pair(&clock, left, stream(10.0, 33.3, 0, 3, R));
    let e = cam.capture().unwrap_err();
    match &e {
        DriverError::CameraUnplugged {
            device,
            attempts,
            last_error,
            ..
        } => {
            assert_eq!(device, "/dev/left");
            assert_eq!(*attempts, 3);
            assert!(last_error.contains("open"), "{last_error}");
        }
        other => panic!("expected CameraUnplugged, got {other}"),
    }
    assert!(e.to_string().contains("by-id"), "{e}");
    assert_eq!(cam.left().reopen_calls, 3);
}

fn corrupt_at(t: f64, seq: u64) -> ScriptEvent {
    let mut ev = frame_at(t, seq, L);
    if let ScriptEvent::Frame { frame, .. } = &mut ev {
        frame.raw.data.truncate(1);
    }
    ev
}

#[test]
fn a_corrupt_frame_is_skipped() {
    let clock = ScriptClock::at(ms(0.0));
    let mut left = vec![corrupt_at(10.0, 0)];
    left.extend(stream(43.0, 33.3, 1, 3, L));
    let mut cam = pair(&clock, left, stream(45.0, 33.3, 0, 3, R));
    let p = cam.capture().unwrap();
    assert_eq!(p.left.sequence, 1);
    assert_eq!(cam.last_report().left.corrupt, 1);
}

#[test]
fn corrupt_frames_in_a_row_are_an_error() {
    let clock = ScriptClock::at(ms(0.0));
    let left = vec![
        corrupt_at(10.0, 0),
        corrupt_at(43.0, 1),
        frame_at(76.0, 2, L),
    ];
    let mut cam = pair(&clock, left, stream(45.0, 33.3, 0, 3, R));
    let e = cam.capture().unwrap_err();
    assert!(
        matches!(e, DriverError::FrameDecode { sequence: 1, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("truncated"), "{e}");
}

#[test]
fn bad_configs_are_refused() {
    let clock = ScriptClock::at(ms(0.0));
    let bad = PairingConfig {
        frame_timeout: Duration::ZERO,
        ..config()
    };
    let r = StereoPair::new(
        ScriptedSource::new("a", &clock, vec![]),
        ScriptedSource::new("b", &clock, vec![]),
        bad,
    );
    assert!(matches!(r, Err(DriverError::CameraSetting { .. })));
}

proptest! {
    /// Whatever the jitter, drops and request time, a returned pair is fresh and within skew,
    /// and an error is one of the documented kinds.
    #[test]
    fn returned_pairs_are_fresh_and_within_skew(
        request_ms in 0.0f64..300.0,
        offset_ms in -20.0f64..20.0,
        jitter in proptest::collection::vec((0.0f64..6.0, 0.0f64..6.0, any::<bool>(), any::<bool>()), 40),
    ) {
        let clock = ScriptClock::at(ms(request_ms));
        let mut left = Vec::new();
        let mut right = Vec::new();
        for (i, (jl, jr, drop_l, drop_r)) in jitter.iter().enumerate() {
            let base = 33.3 * i as f64;
            if !drop_l { left.push(frame_at(base + jl, i as u64, L)); }
            if !drop_r { right.push(frame_at(base + offset_ms.max(-base) + jr + 20.0, i as u64, R)); }
        }
        let mut cam = StereoPair::new(
            ScriptedSource::new("/dev/left", &clock, left).with_margin(1),
            ScriptedSource::new("/dev/right", &clock, right).with_margin(1),
            config(),
        )
        .unwrap();
        match cam.capture() {
            Ok(p) => {
                prop_assert!(p.left.timestamp >= ms(request_ms));
                prop_assert!(p.right.timestamp >= ms(request_ms));
                prop_assert!(p.left.timestamp.abs_diff(p.right.timestamp) <= ms(10.0));
            }
            Err(DriverError::NoStereoPair { .. }) | Err(DriverError::CameraStalled { .. }) => {}
            Err(other) => prop_assert!(false, "unexpected error {other}"),
        }
    }
}
