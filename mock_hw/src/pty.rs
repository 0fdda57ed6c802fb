//! The line both servo emulators serve (Dynamixel `servo_emu`, Feetech `feetech_emu`): a
//! pseudo-terminal in raw mode whose slave side a driver opens (through a symlink at a chosen
//! path, like `/dev/ttyUSB0`) and whose master side a thread answers until stopped. Only the
//! line is shared; each emulator decodes and answers with its own codec.

use std::fs::File;
use std::io::{ErrorKind, Read, Write};
use std::os::fd::{AsFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};

use crate::MockError;

fn pty_err(what: &'static str) -> impl FnOnce(nix::Error) -> MockError {
    move |e| MockError::Pty {
        what,
        source: std::io::Error::from(e),
    }
}

/// An open pty: the master side the emulator answers on (non-blocking), the slave side kept
/// open so the line stays up between a driver's opens, and the slave's path.
pub(crate) struct Line {
    /// The master side.
    pub master: File,
    /// The slave side.
    pub slave: OwnedFd,
    /// The slave's path (e.g. `/dev/pts/7`).
    pub path: PathBuf,
}

/// Open a pty in raw mode with a non-blocking master.
pub(crate) fn open_line() -> Result<Line, MockError> {
    let pty = nix::pty::openpty(None, None).map_err(pty_err("openpty"))?;
    let mut tio = tcgetattr(pty.slave.as_fd()).map_err(pty_err("tcgetattr"))?;
    cfmakeraw(&mut tio);
    tcsetattr(pty.slave.as_fd(), SetArg::TCSANOW, &tio).map_err(pty_err("tcsetattr"))?;
    let path = nix::unistd::ttyname(pty.slave.as_fd()).map_err(pty_err("ttyname"))?;
    let flags = fcntl(&pty.master, FcntlArg::F_GETFL).map_err(pty_err("fcntl"))?;
    fcntl(
        &pty.master,
        FcntlArg::F_SETFL(OFlag::from_bits_retain(flags) | OFlag::O_NONBLOCK),
    )
    .map_err(pty_err("fcntl"))?;
    Ok(Line {
        master: File::from(pty.master),
        slave: pty.slave,
        path,
    })
}

/// Point the symlink `link` at `target`, replacing an older symlink but never a file.
pub(crate) fn make_link(link: &Path, target: &Path) -> Result<(), MockError> {
    match std::fs::symlink_metadata(link) {
        Ok(m) if m.file_type().is_symlink() => {
            std::fs::remove_file(link).map_err(|e| MockError::Link {
                path: link.to_path_buf(),
                source: e,
            })?;
        }
        Ok(_) => {
            return Err(MockError::Link {
                path: link.to_path_buf(),
                source: std::io::Error::new(
                    ErrorKind::AlreadyExists,
                    "exists and is not a symlink; not replacing it",
                ),
            })
        }
        Err(_) => {}
    }
    std::os::unix::fs::symlink(target, link).map_err(|e| MockError::Link {
        path: link.to_path_buf(),
        source: e,
    })
}

/// Bytes the driver wrote, waiting up to 20 ms: `None` when there were none (the emulator then
/// lets its servos' time catch up) or the read failed (logged as `who`'s).
pub(crate) fn read_some(master: &mut File, buf: &mut [u8], who: &str) -> Option<usize> {
    let readable = {
        let mut fds = [PollFd::new(master.as_fd(), PollFlags::POLLIN)];
        match poll(&mut fds, PollTimeout::from(20u8)) {
            Ok(n) if n > 0 => fds[0]
                .revents()
                .is_some_and(|r| r.contains(PollFlags::POLLIN)),
            _ => false,
        }
    };
    if !readable {
        return None;
    }
    match master.read(buf) {
        Ok(n) => Some(n),
        Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
            Some(0)
        }
        Err(e) => {
            tracing::debug!("{who}: read from pty master failed: {e}");
            std::thread::sleep(Duration::from_millis(5));
            Some(0)
        }
    }
}

/// Write with a bounded wait: if nobody reads the line, replies are lost as on a real bus.
pub(crate) fn write_all(master: &mut File, mut bytes: &[u8]) {
    let deadline = Instant::now() + Duration::from_millis(100);
    while !bytes.is_empty() && Instant::now() < deadline {
        match master.write(bytes) {
            Ok(n) => bytes = &bytes[n..],
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
                let mut fds = [PollFd::new(master.as_fd(), PollFlags::POLLOUT)];
                let _ = poll(&mut fds, PollTimeout::from(5u8));
            }
            Err(_) => return,
        }
    }
}

/// The thread answering a line, and the symlink to remove when it stops.
pub(crate) struct Served {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    link: Option<PathBuf>,
}

impl Served {
    /// Run `serve` on a thread named `name` until [`Served::shutdown`]; it gets the stop flag.
    pub(crate) fn spawn<F>(name: &str, link: Option<PathBuf>, serve: F) -> Result<Self, MockError>
    where
        F: FnOnce(Arc<AtomicBool>) + Send + 'static,
    {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || serve(flag))
            .map_err(|e| MockError::Pty {
                what: "spawn",
                source: e,
            })?;
        Ok(Self {
            stop,
            thread: Some(thread),
            link,
        })
    }

    /// The symlink, if any.
    pub(crate) fn link(&self) -> Option<&Path> {
        self.link.as_deref()
    }

    /// Stop the thread, wait for it, remove the symlink (only if it still is one).
    pub(crate) fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(link) = &self.link {
            if std::fs::symlink_metadata(link).is_ok_and(|m| m.file_type().is_symlink()) {
                let _ = std::fs::remove_file(link);
            }
        }
    }
}

/// Whether the serving thread should stop.
pub(crate) fn stopping(stop: &AtomicBool) -> bool {
    stop.load(Ordering::SeqCst)
}
