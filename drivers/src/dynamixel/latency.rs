//! The FTDI latency timer of a USB-serial port (the U2D2 is an FTDI FT232H): Linux exposes it
//! at `/sys/bus/usb-serial/devices/ttyUSBn/latency_timer` in ms, default 16. Above 1 ms it
//! dominates every read on the bus.

use std::path::{Path, PathBuf};
use std::time::Duration;

/// Where Linux lists USB-serial devices.
pub const SYSFS_USB_SERIAL: &str = "/sys/bus/usb-serial/devices";

/// A port's latency timer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LatencyTimer {
    /// The sysfs file it was read from.
    pub sysfs_path: PathBuf,
    /// Its value.
    pub value: Duration,
}

impl LatencyTimer {
    /// How to set it to 1 ms, now and for good, in words for people.
    pub fn fix(&self) -> String {
        format!(
            "echo 1 | sudo tee {} ; to keep it, add a udev rule: \
             ACTION==\"add\", SUBSYSTEM==\"usb-serial\", DRIVER==\"ftdi_sio\", ATTR{{latency_timer}}=\"1\" \
             (e.g. /etc/udev/rules.d/99-dynamixel-latency.rules)",
            self.sysfs_path.display()
        )
    }
}

/// The latency timer of `port` (following symlinks such as `/dev/serial/by-id/…`), looked up
/// under `sysfs_root`; `None` when the port is not a USB-serial device (a pty, a native UART).
pub fn latency_timer_in(sysfs_root: &Path, port: &Path) -> Option<LatencyTimer> {
    let real = std::fs::canonicalize(port).unwrap_or_else(|_| port.to_path_buf());
    let name = real.file_name()?;
    let sysfs_path = sysfs_root.join(name).join("latency_timer");
    let text = std::fs::read_to_string(&sysfs_path).ok()?;
    let ms: u64 = text.trim().parse().ok()?;
    Some(LatencyTimer {
        sysfs_path,
        value: Duration::from_millis(ms),
    })
}

/// [`latency_timer_in`] under [`SYSFS_USB_SERIAL`].
pub fn latency_timer(port: &Path) -> Option<LatencyTimer> {
    latency_timer_in(Path::new(SYSFS_USB_SERIAL), port)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_fake_sysfs() {
        let root = std::env::temp_dir().join(format!("hips-sysfs-{}", std::process::id()));
        std::fs::create_dir_all(root.join("ttyUSB7")).unwrap();
        std::fs::write(root.join("ttyUSB7/latency_timer"), "16\n").unwrap();
        let t = latency_timer_in(&root, Path::new("/dev/ttyUSB7")).unwrap();
        assert_eq!(t.value, Duration::from_millis(16));
        assert!(t.fix().contains("ttyUSB7/latency_timer"));
        assert_eq!(latency_timer_in(&root, Path::new("/dev/pts/3")), None);
        std::fs::remove_dir_all(&root).unwrap();
    }
}
