//! The pixel formats the camera driver captures and decodes.

use std::fmt;
use std::str::FromStr;

use crate::DriverError;

/// A V4L2 pixel format this driver can decode to 8-bit grayscale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    /// Motion JPEG (`MJPG`): one JPEG per frame. Least USB bandwidth; two cameras on one bus
    /// usually need it at 640x480 and above.
    Mjpeg,
    /// Packed YUV 4:2:2 (`YUYV`): Y0 U Y1 V, 2 bytes per pixel. The luma (Y) is used.
    Yuyv,
    /// 8-bit grayscale (`GREY`), 1 byte per pixel.
    Grey,
}

impl PixelFormat {
    /// All formats, in the order they are preferred for two cameras on one USB bus.
    pub const ALL: [PixelFormat; 3] = [PixelFormat::Mjpeg, PixelFormat::Yuyv, PixelFormat::Grey];

    /// The V4L2 four-character code.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Mjpeg => *b"MJPG",
            PixelFormat::Yuyv => *b"YUYV",
            PixelFormat::Grey => *b"GREY",
        }
    }

    /// The format of a V4L2 four-character code, `None` when this driver cannot decode it.
    pub fn from_fourcc(code: [u8; 4]) -> Option<PixelFormat> {
        PixelFormat::ALL.into_iter().find(|f| f.fourcc() == code)
    }

    /// Bytes per pixel of the uncompressed formats; `None` for MJPEG.
    pub fn bytes_per_pixel(self) -> Option<usize> {
        match self {
            PixelFormat::Mjpeg => None,
            PixelFormat::Yuyv => Some(2),
            PixelFormat::Grey => Some(1),
        }
    }

    /// The lower-case name used on the command line and in metadata (`mjpeg`, `yuyv`, `grey`).
    pub fn name(self) -> &'static str {
        match self {
            PixelFormat::Mjpeg => "mjpeg",
            PixelFormat::Yuyv => "yuyv",
            PixelFormat::Grey => "grey",
        }
    }
}

impl fmt::Display for PixelFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for PixelFormat {
    type Err = DriverError;

    /// Parses `mjpeg`/`mjpg`, `yuyv`/`yuy2`, `grey`/`gray`/`y8` (any case).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "mjpeg" | "mjpg" => Ok(PixelFormat::Mjpeg),
            "yuyv" | "yuy2" => Ok(PixelFormat::Yuyv),
            "grey" | "gray" | "y8" => Ok(PixelFormat::Grey),
            _ => Err(DriverError::CameraSetting {
                setting: "format".into(),
                what: format!("`{s}` is not one of mjpeg, yuyv, grey"),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourcc_round_trips() {
        for f in PixelFormat::ALL {
            assert_eq!(PixelFormat::from_fourcc(f.fourcc()), Some(f));
            assert_eq!(f.name().parse::<PixelFormat>().unwrap(), f);
        }
        assert_eq!(PixelFormat::from_fourcc(*b"H264"), None);
    }

    #[test]
    fn parses_aliases_and_refuses_unknown() {
        assert_eq!("MJPG".parse::<PixelFormat>().unwrap(), PixelFormat::Mjpeg);
        assert_eq!("gray".parse::<PixelFormat>().unwrap(), PixelFormat::Grey);
        let e = "h264".parse::<PixelFormat>().unwrap_err().to_string();
        assert!(e.contains("h264") && e.contains("mjpeg"), "{e}");
    }
}
