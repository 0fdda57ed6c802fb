//! The clock V4L2 buffer timestamps are taken on.

use std::time::Duration;

use crate::DriverError;

/// The present CLOCK_MONOTONIC time, the clock of V4L2 buffers flagged
/// `V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC` (as UVC cameras' are).
pub fn monotonic_now() -> Result<Duration, DriverError> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; clock_gettime only writes into it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return Err(DriverError::Io {
            device: "CLOCK_MONOTONIC".into(),
            source: std::io::Error::last_os_error(),
        });
    }
    let secs = u64::try_from(ts.tv_sec).unwrap_or(0);
    let nanos = u32::try_from(ts.tv_nsec).unwrap_or(0);
    Ok(Duration::new(secs, nanos))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_does_not_go_back() {
        let a = monotonic_now().unwrap();
        std::thread::sleep(Duration::from_millis(2));
        let b = monotonic_now().unwrap();
        assert!(b >= a + Duration::from_millis(2), "{a:?} then {b:?}");
        assert!(a > Duration::ZERO);
    }
}
