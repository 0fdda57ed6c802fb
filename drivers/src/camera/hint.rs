//! What to tell the user when a camera operation fails with a given OS error.

/// A hint for an OS error from a V4L2 call made while doing `what` (e.g. `start streaming`).
/// Empty when nothing more useful than the error itself is known.
pub fn hint_for_os_error(errno: Option<i32>, what: &str) -> String {
    match errno {
        Some(libc::ENOSPC) => "This is USB bandwidth, not disk space: the cameras on this USB bus \
             ask for more isochronous bandwidth than it has. Use --format mjpeg, a lower --size or \
             --fps, or put each camera on its own USB controller (not just another port of the \
             same hub)."
            .into(),
        Some(libc::EBUSY) => "Another program has this camera open (a browser, cheese, another \
             hips); close it. `fuser -v /dev/video*` shows who."
            .into(),
        Some(libc::EACCES) | Some(libc::EPERM) => "No permission for the device: add yourself to \
             the `video` group (`sudo usermod -aG video $USER`, then log in again)."
            .into(),
        Some(libc::ENOENT) => "No such device: check `hips camera list`; prefer the stable \
             /dev/v4l/by-id/… paths, since /dev/videoN numbers change when cameras are replugged."
            .into(),
        Some(libc::ENODEV) => "The camera disappeared (unplugged, or the USB port reset). Check \
             the cable; a powered hub helps when the port browns out."
            .into(),
        Some(libc::EINVAL) if what.contains("format") || what.contains("frame rate") => {
            "The device refused the setting; `hips camera list` shows its formats and sizes.".into()
        }
        Some(libc::ENOTTY) | Some(libc::EINVAL) if what.contains("capabilit") => {
            "This is not a V4L2 video capture node (many cameras also create a metadata node; \
             use the other /dev/videoN of the pair)."
                .into()
        }
        _ => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enospc_is_explained_as_usb_bandwidth() {
        let h = hint_for_os_error(Some(libc::ENOSPC), "start streaming");
        assert!(h.contains("USB bandwidth") && h.contains("mjpeg"), "{h}");
    }

    #[test]
    fn other_errors_get_their_own_hints() {
        assert!(hint_for_os_error(Some(libc::EBUSY), "open").contains("Another program"));
        assert!(hint_for_os_error(Some(libc::EACCES), "open").contains("video"));
        assert!(hint_for_os_error(Some(libc::ENOENT), "open").contains("by-id"));
        assert!(hint_for_os_error(Some(libc::EINVAL), "set format").contains("camera list"));
        assert!(hint_for_os_error(Some(libc::EINVAL), "query capabilities").contains("metadata"));
        assert_eq!(hint_for_os_error(Some(libc::EIO), "read"), "");
        assert_eq!(hint_for_os_error(None, "read"), "");
    }
}
