//! The emulator's own clock: simulated time advanced per request (tests never sleep) or real
//! time (a person watching `hips mock-servo`).

use std::time::{Duration, Instant};

/// How emulator time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockMode {
    /// Each received instruction packet advances time by this step.
    PerRequest(Duration),
    /// Time follows the wall clock.
    RealTime,
}

/// Emulator time.
#[derive(Debug, Clone)]
pub struct Clock {
    mode: ClockMode,
    now: Duration,
    last_real: Instant,
}

impl Clock {
    /// A clock at time zero.
    pub fn new(mode: ClockMode) -> Self {
        Self {
            mode,
            now: Duration::ZERO,
            last_real: Instant::now(),
        }
    }

    /// The clock mode.
    pub fn mode(&self) -> ClockMode {
        self.mode
    }

    /// Emulator time since start.
    pub fn now(&self) -> Duration {
        self.now
    }

    /// Advance for one received request; returns the step taken.
    pub fn on_request(&mut self) -> Duration {
        match self.mode {
            ClockMode::PerRequest(step) => {
                self.now += step;
                step
            }
            ClockMode::RealTime => self.catch_up(),
        }
    }

    /// Bring real-time clocks up to the wall clock (no-op for simulated time); returns the step.
    pub fn catch_up(&mut self) -> Duration {
        match self.mode {
            ClockMode::PerRequest(_) => Duration::ZERO,
            ClockMode::RealTime => {
                let t = Instant::now();
                let dt = t.saturating_duration_since(self.last_real);
                self.last_real = t;
                self.now += dt;
                dt
            }
        }
    }

    /// Advance simulated time by `dt` by hand (both modes).
    pub fn advance(&mut self, dt: Duration) {
        self.now += dt;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_request_steps() {
        let mut c = Clock::new(ClockMode::PerRequest(Duration::from_millis(5)));
        c.on_request();
        c.on_request();
        assert_eq!(c.now(), Duration::from_millis(10));
        assert_eq!(c.catch_up(), Duration::ZERO);
    }
}
