//! Which physical camera a device node is: its USB serial number and port path, read from
//! sysfs, and the check of a rig's recorded identity at open (a left/right swap is refused).
//!
//! Two identical cameras without serial numbers (typical ELP and Arducam pairs) get the same
//! `/dev/v4l/by-id` name, and `/dev/videoN` numbers can swap after a reboot. What stays is the
//! USB port path (`1-2.3`: bus 1, port 2, hub port 3), which the `/dev/v4l/by-path` links name.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::DriverError;

/// The USB identity of one camera.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UsbIdentity {
    /// USB vendor id (hex, e.g. `046d`).
    pub vendor_id: String,
    /// USB product id (hex, e.g. `082d`).
    pub product_id: String,
    /// The device's serial number, `None` when it has none (or an empty one).
    pub serial: Option<String>,
    /// USB port path (`1-2.3`), stable while the camera stays in the same port.
    pub port: String,
}

impl UsbIdentity {
    /// Whether `other` is a camera of the same model that this one cannot be told apart from
    /// by id (same vendor and product, and no serial numbers or equal ones).
    pub fn indistinguishable_from(&self, other: &UsbIdentity) -> bool {
        self.vendor_id == other.vendor_id
            && self.product_id == other.product_id
            && self.serial == other.serial
    }

    /// Whether it matches `expected`.
    pub fn matches(&self, expected: &ExpectedIdentity) -> bool {
        match expected {
            ExpectedIdentity::Serial(s) => self.serial.as_deref() == Some(s.as_str()),
            ExpectedIdentity::UsbPort(p) => &self.port == p,
        }
    }
}

/// The identity a rig records for a camera.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum ExpectedIdentity {
    /// The USB serial number.
    Serial(String),
    /// The USB port path (`1-2.3`).
    UsbPort(String),
}

impl std::fmt::Display for ExpectedIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExpectedIdentity::Serial(s) => write!(f, "serial {s}"),
            ExpectedIdentity::UsbPort(p) => write!(f, "USB port {p}"),
        }
    }
}

fn read_attr(dir: &Path, name: &str) -> Option<String> {
    let v = std::fs::read_to_string(dir.join(name)).ok()?;
    let v = v.trim();
    (!v.is_empty()).then(|| v.to_string())
}

/// The USB identity of video node `node` (a `/dev/videoN` or a link to one), from the sysfs
/// tree at `sys_root` (normally `/sys`). `None` for a node that is not a USB device.
pub fn usb_identity(node: &Path, sys_root: &Path) -> Option<UsbIdentity> {
    let real = std::fs::canonicalize(node).ok()?;
    let name = real.file_name()?;
    let interface =
        std::fs::canonicalize(sys_root.join("class/video4linux").join(name).join("device")).ok()?;
    // The interface (`1-2:1.0`) sits in its USB device's folder (`1-2`), which has the ids.
    let usb: PathBuf = interface.parent()?.to_path_buf();
    Some(UsbIdentity {
        vendor_id: read_attr(&usb, "idVendor")?,
        product_id: read_attr(&usb, "idProduct")?,
        serial: read_attr(&usb, "serial"),
        port: usb.file_name()?.to_str()?.to_string(),
    })
}

/// Check the identities found at open against those the rig records: refuses a left/right
/// swap (each camera carries the other's identity) and any other mismatch, naming both.
/// `found` is `None` for a camera whose identity could not be read (then it is refused only
/// if an identity is expected).
pub fn check_pair_identity(
    names: [&str; 2],
    expected: [Option<&ExpectedIdentity>; 2],
    found: [Option<&UsbIdentity>; 2],
) -> Result<(), DriverError> {
    let side = ["left", "right"];
    let swapped = matches!(
        (expected, found),
        ([Some(el), Some(er)], [Some(fl), Some(fr)])
            if fl.matches(er) && fr.matches(el) && !fl.matches(el)
    );
    if swapped {
        return Err(DriverError::CameraIdentity {
            device: names[0].into(),
            what: format!(
                "left and right are swapped: the left device {} is the rig's right camera \
                 and the right device {} its left",
                names[0], names[1]
            ),
            hint: "Swap left_device and right_device in the rig (or the cables); `hips camera \
                   list` shows each camera's serial and USB port."
                .into(),
        });
    }
    for k in 0..2 {
        let Some(want) = expected[k] else { continue };
        match found[k] {
            Some(got) if got.matches(want) => {}
            Some(got) => {
                return Err(DriverError::CameraIdentity {
                    device: names[k].into(),
                    what: format!(
                        "the {} camera should have {want}, this one has serial {} at USB port {}",
                        side[k],
                        got.serial.as_deref().unwrap_or("(none)"),
                        got.port
                    ),
                    hint: "Plug the cameras back as the rig records them, or update the rig \
                           from `hips camera list`."
                        .into(),
                })
            }
            None => {
                return Err(DriverError::CameraIdentity {
                    device: names[k].into(),
                    what: format!(
                        "the {} camera should have {want}, but its USB identity cannot be read",
                        side[k]
                    ),
                    hint: "Identity checks need a USB camera with sysfs (/sys/class/video4linux)."
                        .into(),
                })
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake /dev and /sys with cameras at the given (node, port, serial).
    pub(crate) fn fake_system(cams: &[(&str, &str, Option<&str>)]) -> tempfile::TempDir {
        let root = tempfile::tempdir().unwrap();
        let dev = root.path().join("dev");
        let class = root.path().join("sys/class/video4linux");
        std::fs::create_dir_all(&dev).unwrap();
        std::fs::create_dir_all(&class).unwrap();
        for (node, port, serial) in cams {
            std::fs::write(dev.join(node), b"").unwrap();
            let usb = root.path().join("sys/devices/pci0/usb1").join(port);
            let interface = usb.join(format!("{port}:1.0"));
            std::fs::create_dir_all(&interface).unwrap();
            std::fs::write(usb.join("idVendor"), "32e4\n").unwrap();
            std::fs::write(usb.join("idProduct"), "9750\n").unwrap();
            if let Some(s) = serial {
                std::fs::write(usb.join("serial"), format!("{s}\n")).unwrap();
            }
            std::fs::create_dir_all(class.join(node)).unwrap();
            std::os::unix::fs::symlink(&interface, class.join(node).join("device")).unwrap();
        }
        root
    }

    #[test]
    fn identity_is_read_from_sysfs_through_links() {
        let root = fake_system(&[("video0", "1-2", Some("A1")), ("video2", "1-3.1", None)]);
        let sys = root.path().join("sys");
        let link = root.path().join("by-path-link");
        std::os::unix::fs::symlink(root.path().join("dev/video2"), &link).unwrap();
        let a = usb_identity(&root.path().join("dev/video0"), &sys).unwrap();
        assert_eq!(
            a,
            UsbIdentity {
                vendor_id: "32e4".into(),
                product_id: "9750".into(),
                serial: Some("A1".into()),
                port: "1-2".into(),
            }
        );
        let b = usb_identity(&link, &sys).unwrap();
        assert_eq!((b.serial.as_deref(), b.port.as_str()), (None, "1-3.1"));
        assert!(!a.indistinguishable_from(&b));
        let c = UsbIdentity {
            port: "1-4".into(),
            ..b.clone()
        };
        assert!(b.indistinguishable_from(&c), "no serials, same model");
        assert!(usb_identity(&root.path().join("dev/video9"), &sys).is_none());
    }

    #[test]
    fn a_swap_is_refused_and_a_stranger_named() {
        let l = UsbIdentity {
            vendor_id: "32e4".into(),
            product_id: "9750".into(),
            serial: None,
            port: "1-2".into(),
        };
        let r = UsbIdentity {
            port: "1-3".into(),
            ..l.clone()
        };
        let el = ExpectedIdentity::UsbPort("1-2".into());
        let er = ExpectedIdentity::UsbPort("1-3".into());
        let names = ["/dev/video0", "/dev/video2"];
        check_pair_identity(names, [Some(&el), Some(&er)], [Some(&l), Some(&r)]).unwrap();
        let e = check_pair_identity(names, [Some(&el), Some(&er)], [Some(&r), Some(&l)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("swapped"), "{e}");
        let serial = ExpectedIdentity::Serial("XYZ".into());
        let e = check_pair_identity(names, [Some(&serial), None], [Some(&l), Some(&r)])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("serial XYZ") && e.contains("USB port 1-2"),
            "{e}"
        );
        let e = check_pair_identity(names, [None, Some(&er)], [Some(&l), None])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/dev/video2") && e.contains("cannot be read"),
            "{e}"
        );
        check_pair_identity(names, [None, None], [None, None]).unwrap();
    }
}
