//! The one error type of the `mock_hw` crate.

use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong in the simulated hardware (including injected faults, which are
/// reported as such). Modules add their variants here.
#[derive(Debug, Error)]
pub enum MockError {
    /// A fault injected on purpose by a test or a fault plan.
    #[error("injected fault: {0}")]
    Injected(String),
    /// Creating or configuring the pseudo-terminal of the servo emulator failed.
    #[error("servo emulator pty: {what} failed: {source}")]
    Pty {
        /// The step that failed (`openpty`, `tcsetattr`, …).
        what: &'static str,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The symlink to the emulator's pty could not be made.
    #[error("servo emulator link {}: {source}", path.display())]
    Link {
        /// Where the symlink was to go.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An emulator configuration value that cannot be used.
    #[error("servo emulator config: {field}: {reason}")]
    Config {
        /// The offending field.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
}
