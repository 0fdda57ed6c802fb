//! A bounded frame ring between a camera's capture thread and its consumer.
//!
//! The capture thread always has somewhere to put a frame: when the ring is full the oldest
//! frame is overwritten (it is stale anyway: `capture` wants frames exposed after it was
//! called). The thread ends the ring with the reason it stopped.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// Why a capture thread stopped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RingEnd {
    /// The device disappeared (ENODEV).
    pub disconnected: bool,
    /// What the thread was doing.
    pub what: String,
    /// The OS error number, if any.
    pub errno: Option<i32>,
    /// The error text.
    pub message: String,
}

/// What a `pop` got instead of an item.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PopError {
    /// Nothing arrived within the timeout.
    Timeout,
    /// The producer stopped, for this reason (after all items were taken).
    Ended(RingEnd),
}

struct State<T> {
    items: VecDeque<T>,
    overwritten: u64,
    end: Option<RingEnd>,
}

/// A bounded multi-producer ring that overwrites its oldest item when full.
pub struct FrameRing<T> {
    capacity: usize,
    state: Mutex<State<T>>,
    ready: Condvar,
}

impl<T> FrameRing<T> {
    /// A ring holding at most `capacity` (≥ 1) items.
    pub fn new(capacity: usize) -> Self {
        FrameRing {
            capacity: capacity.max(1),
            state: Mutex::new(State {
                items: VecDeque::new(),
                overwritten: 0,
                end: None,
            }),
            ready: Condvar::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State<T>> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Add an item, overwriting the oldest when full.
    pub fn push(&self, item: T) {
        let mut s = self.lock();
        if s.items.len() >= self.capacity {
            s.items.pop_front();
            s.overwritten += 1;
        }
        s.items.push_back(item);
        self.ready.notify_all();
    }

    /// Mark the ring ended; later pops return the items left, then `end`.
    pub fn end(&self, end: RingEnd) {
        let mut s = self.lock();
        s.end.get_or_insert(end);
        self.ready.notify_all();
    }

    /// Take the oldest item, waiting at most `timeout` (host time).
    pub fn pop(&self, timeout: Duration) -> Result<T, PopError> {
        let deadline = Instant::now() + timeout;
        let mut s = self.lock();
        loop {
            if let Some(item) = s.items.pop_front() {
                return Ok(item);
            }
            if let Some(end) = &s.end {
                return Err(PopError::Ended(end.clone()));
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(PopError::Timeout);
            }
            s = self
                .ready
                .wait_timeout(s, deadline - now)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
    }

    /// Items overwritten so far because the consumer did not keep up (or was idle).
    pub fn overwritten(&self) -> u64 {
        self.lock().overwritten
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn full_ring_overwrites_the_oldest() {
        let r = FrameRing::new(3);
        for i in 0..5 {
            r.push(i);
        }
        assert_eq!(r.overwritten(), 2);
        let got: Vec<i32> = (0..3).map(|_| r.pop(Duration::ZERO).unwrap()).collect();
        assert_eq!(got, vec![2, 3, 4]);
        assert_eq!(r.pop(Duration::from_millis(1)), Err(PopError::Timeout));
    }

    #[test]
    fn end_is_reported_after_the_remaining_items() {
        let r = FrameRing::new(4);
        r.push(7);
        let end = RingEnd {
            disconnected: true,
            what: "dequeue buffer".into(),
            errno: Some(libc::ENODEV),
            message: "No such device".into(),
        };
        r.end(end.clone());
        assert_eq!(r.pop(Duration::ZERO), Ok(7));
        assert_eq!(r.pop(Duration::ZERO), Err(PopError::Ended(end)));
    }

    #[test]
    fn pop_wakes_when_another_thread_pushes() {
        let r = Arc::new(FrameRing::new(2));
        let p = Arc::clone(&r);
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            p.push(42);
        });
        assert_eq!(r.pop(Duration::from_secs(5)), Ok(42));
        t.join().unwrap();
    }
}
