//! The one error type of the `mock_hw` crate.

use thiserror::Error;

/// Everything that can go wrong in the simulated hardware (including injected faults, which are
/// reported as such). Modules add their variants here.
#[derive(Debug, Error)]
pub enum MockError {
    /// A fault injected on purpose by a test or a fault plan.
    #[error("injected fault: {0}")]
    Injected(String),
}
