//! Which frames are certainly exposed after a request, counted by sequence number.
//!
//! A camera exposes frame `k` from `s_k` for the exposure time `E`; the frame reaches the
//! host's capture thread after a further latency `L` (sensor readout, JPEG encoding, USB
//! transfer, driver), at `d_k = s_k + E + L`. At a request at time `t`, let `j` be the newest
//! sequence number the host has received. Frame `j + 1` had not arrived, so
//! `s_{j+1} > t − (E + L)`, and frame `j + 1 + m` began its exposure at
//! `s_{j+1} + m·T > t − (E + L) + m·T` (frame interval `T`). It is therefore certainly exposed
//! after the request when `m·T ≥ E + L`:
//!
//! ```text
//! first fresh sequence = j + 1 + ceil((E + L) / T)
//! ```
//!
//! This holds whatever the timestamps say, so it does not rest on the kernel's timestamp
//! convention or an estimated exposure start. Under auto exposure `E` is bounded by `T` (the
//! camera is kept from lowering its frame rate). The measured margins of the simulated
//! pipeline (`cargo test -p drivers freshness_margin -- --nocapture`) are in `docs/cameras.md`,
//! with the LED check for a real camera.

use std::time::Duration;

/// The margin `ceil((exposure + latency) / interval)` in frames (at least 0; an unknown, zero
/// interval counts as 1/30 s).
pub fn fresh_margin_frames(exposure: Duration, latency: Duration, interval: Duration) -> u64 {
    let t = if interval.is_zero() {
        1.0 / 30.0
    } else {
        interval.as_secs_f64()
    };
    let d = (exposure + latency).as_secs_f64();
    // A hair of tolerance so that an exact multiple is not rounded up by float error.
    ((d / t) - 1e-9).ceil().max(0.0) as u64
}

/// The first sequence number certainly exposed after a request, given the newest sequence
/// number received before it (`None`: nothing received since the stream started at 0).
pub fn first_fresh_sequence(latest: Option<u64>, margin_frames: u64) -> u64 {
    latest.map_or(0, |j| j + 1) + margin_frames
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A simulated camera pipeline: frame k exposed from `phase + k·T` for `E`, delivered
    /// `E + L` after its exposure began. Returns the smallest margin m for which, at every one of
    /// `steps` request times over 10 frame intervals, frame `j + 1 + m` began after the request.
    fn measured_margin(t_ms: f64, e_ms: f64, l_ms: f64, steps: usize) -> u64 {
        let phase = 3.7;
        let mut need = 0u64;
        for i in 0..steps {
            let request = 100.0 + 10.0 * t_ms * i as f64 / steps as f64;
            let start = |k: u64| phase + t_ms * k as f64;
            // Newest frame delivered by the request.
            let latest = (0..)
                .take_while(|&k| start(k) + e_ms + l_ms <= request)
                .last();
            let first_after = (0..).find(|&k| start(k) >= request).unwrap();
            let next = latest.map_or(0, |j| j + 1);
            need = need.max(first_after.saturating_sub(next));
        }
        need
    }

    #[test]
    fn freshness_margin_covers_exposure_and_latency_on_the_simulated_pipeline() {
        println!("| fps | exposure (ms) | latency (ms) | margin needed (frames) | formula |");
        println!("|---|---|---|---|---|");
        for (fps, e_ms, l_ms) in [
            (30.0, 33.3, 100.0),
            (30.0, 10.0, 50.0),
            (30.0, 33.3, 0.0),
            (15.0, 66.6, 100.0),
            (60.0, 5.0, 40.0),
            (30.0, 2.0, 5.0),
        ] {
            let t_ms = 1000.0 / fps;
            let measured = measured_margin(t_ms, e_ms, l_ms, 2000);
            let formula = fresh_margin_frames(
                Duration::from_secs_f64(e_ms / 1e3),
                Duration::from_secs_f64(l_ms / 1e3),
                Duration::from_secs_f64(t_ms / 1e3),
            );
            println!("| {fps} | {e_ms} | {l_ms} | {measured} | {formula} |");
            // The formula always suffices, and is at most one frame more than the worst case.
            assert!(
                formula >= measured,
                "{fps} fps E {e_ms} L {l_ms}: {formula} < {measured}"
            );
            assert!(
                formula <= measured + 1,
                "{fps} fps E {e_ms} L {l_ms}: {formula} vs {measured}"
            );
        }
    }

    #[test]
    fn margin_is_the_ceiling_in_frames() {
        let ms = Duration::from_millis;
        assert_eq!(fresh_margin_frames(ms(0), ms(0), ms(33)), 0);
        assert_eq!(fresh_margin_frames(ms(33), ms(0), ms(33)), 1);
        assert_eq!(fresh_margin_frames(ms(34), ms(0), ms(33)), 2);
        assert_eq!(fresh_margin_frames(ms(33), ms(100), ms(33)), 5);
        assert_eq!(fresh_margin_frames(ms(10), ms(10), ms(0)), 1);
        assert_eq!(first_fresh_sequence(None, 3), 3);
        assert_eq!(first_fresh_sequence(Some(41), 3), 45);
    }
}
