//! AprilTag families that the C library ships, by name, and their tag bitmaps.

use std::fmt;
use std::str::FromStr;

use apriltag_sys as sys;
use image::GrayImage;

use crate::VisionError;

/// A tag family of the AprilTag 3 C library. The names are the library's (`tag36h11`, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum TagFamily {
    /// `tag16h5`: 30 codes, minimum Hamming distance 5 (weak: false positives are common).
    Tag16h5,
    /// `tag25h9`: 35 codes, minimum Hamming distance 9.
    Tag25h9,
    /// `tag36h11`: 587 codes, minimum Hamming distance 11. The recommended default.
    #[default]
    Tag36h11,
    /// `tagCircle21h7`: circular layout, 38 codes.
    TagCircle21h7,
    /// `tagCircle49h12`: circular layout, 65535 codes.
    TagCircle49h12,
    /// `tagStandard41h12`: 2115 codes, data bits also outside the black border.
    TagStandard41h12,
    /// `tagStandard52h13`: 48714 codes.
    TagStandard52h13,
    /// `tagCustom48h12`: 42211 codes, recursive layout with a hole in the middle.
    TagCustom48h12,
}

impl TagFamily {
    /// Every family, in the order of [`TagFamily::name`] listings.
    pub const ALL: [TagFamily; 8] = [
        TagFamily::Tag16h5,
        TagFamily::Tag25h9,
        TagFamily::Tag36h11,
        TagFamily::TagCircle21h7,
        TagFamily::TagCircle49h12,
        TagFamily::TagStandard41h12,
        TagFamily::TagStandard52h13,
        TagFamily::TagCustom48h12,
    ];

    /// The library's name of the family (`tag36h11`, ...).
    pub fn name(self) -> &'static str {
        match self {
            TagFamily::Tag16h5 => "tag16h5",
            TagFamily::Tag25h9 => "tag25h9",
            TagFamily::Tag36h11 => "tag36h11",
            TagFamily::TagCircle21h7 => "tagCircle21h7",
            TagFamily::TagCircle49h12 => "tagCircle49h12",
            TagFamily::TagStandard41h12 => "tagStandard41h12",
            TagFamily::TagStandard52h13 => "tagStandard52h13",
            TagFamily::TagCustom48h12 => "tagCustom48h12",
        }
    }

    /// Create the C family struct. The caller owns it and must pass it to
    /// [`TagFamily::destroy_raw`] exactly once, after every detector using it is destroyed.
    pub(crate) fn create_raw(self) -> Result<RawFamily, VisionError> {
        // SAFETY: the `*_create` functions take no arguments and return a freshly malloc'ed
        // family (or NULL on allocation failure, checked below).
        let ptr = unsafe {
            match self {
                TagFamily::Tag16h5 => sys::tag16h5_create(),
                TagFamily::Tag25h9 => sys::tag25h9_create(),
                TagFamily::Tag36h11 => sys::tag36h11_create(),
                TagFamily::TagCircle21h7 => sys::tagCircle21h7_create(),
                TagFamily::TagCircle49h12 => sys::tagCircle49h12_create(),
                TagFamily::TagStandard41h12 => sys::tagStandard41h12_create(),
                TagFamily::TagStandard52h13 => sys::tagStandard52h13_create(),
                TagFamily::TagCustom48h12 => sys::tagCustom48h12_create(),
            }
        };
        if ptr.is_null() {
            return Err(VisionError::Library {
                call: "tag*_create",
            });
        }
        Ok(RawFamily { family: self, ptr })
    }

    /// Number of codes (valid ids are `0..code_count()`).
    pub fn code_count(self) -> Result<u32, VisionError> {
        let raw = self.create_raw()?;
        // SAFETY: `raw.ptr` is a valid family created above and destroyed by `raw`'s Drop.
        Ok(unsafe { (*raw.ptr).ncodes })
    }

    /// The bitmap of tag `id`, one pixel per tag cell, including the white outer border
    /// (`total_width` × `total_width` pixels, black 0 and white 255). Cells outside the tag of
    /// the "standard"/"circle" families are transparent in the library; they come out white.
    pub fn bitmap(self, id: u32) -> Result<GrayImage, VisionError> {
        let raw = self.create_raw()?;
        // SAFETY: `raw.ptr` is a valid family until `raw` drops at the end of this function.
        let (ncodes, _) = unsafe { ((*raw.ptr).ncodes, (*raw.ptr).total_width) };
        if id >= ncodes {
            return Err(VisionError::TagIdOutOfRange {
                family: self.name().to_string(),
                id,
                count: ncodes,
            });
        }
        let id_c = i32::try_from(id).map_err(|_| VisionError::TagIdOutOfRange {
            family: self.name().to_string(),
            id,
            count: ncodes,
        })?;
        // SAFETY: valid family and an id below `ncodes`; returns a new image or NULL.
        let im = unsafe { sys::apriltag_to_image(raw.ptr, id_c) };
        if im.is_null() {
            return Err(VisionError::Library {
                call: "apriltag_to_image",
            });
        }
        // SAFETY: `im` is a valid image_u8 with `height` rows of `stride` bytes; it is copied
        // here and destroyed right after.
        let out = unsafe {
            let w = (*im).width.max(0) as u32;
            let h = (*im).height.max(0) as u32;
            let stride = (*im).stride.max(0) as usize;
            let buf = std::slice::from_raw_parts((*im).buf, stride * h as usize);
            let mut out = GrayImage::new(w, h);
            for (y, row) in out.rows_mut().enumerate() {
                for (x, p) in row.enumerate() {
                    p.0[0] = buf[y * stride + x];
                }
            }
            sys::image_u8_destroy(im);
            out
        };
        Ok(out)
    }

    /// Grid geometry: (`total_width`, `width_at_border`) in cells. The detector's corners are
    /// the corners of the `width_at_border` square, centred in the `total_width` bitmap.
    pub fn layout(self) -> Result<(u32, u32), VisionError> {
        let raw = self.create_raw()?;
        // SAFETY: valid family until `raw` drops.
        let (tw, wb) = unsafe { ((*raw.ptr).total_width, (*raw.ptr).width_at_border) };
        Ok((tw.max(0) as u32, wb.max(0) as u32))
    }
}

/// An owned C family struct, destroyed on drop with the family's own `*_destroy`.
#[derive(Debug)]
pub(crate) struct RawFamily {
    family: TagFamily,
    pub(crate) ptr: *mut sys::apriltag_family_t,
}

impl Drop for RawFamily {
    fn drop(&mut self) {
        // SAFETY: `ptr` came from the matching `*_create` and is destroyed once, here.
        unsafe {
            match self.family {
                TagFamily::Tag16h5 => sys::tag16h5_destroy(self.ptr),
                TagFamily::Tag25h9 => sys::tag25h9_destroy(self.ptr),
                TagFamily::Tag36h11 => sys::tag36h11_destroy(self.ptr),
                TagFamily::TagCircle21h7 => sys::tagCircle21h7_destroy(self.ptr),
                TagFamily::TagCircle49h12 => sys::tagCircle49h12_destroy(self.ptr),
                TagFamily::TagStandard41h12 => sys::tagStandard41h12_destroy(self.ptr),
                TagFamily::TagStandard52h13 => sys::tagStandard52h13_destroy(self.ptr),
                TagFamily::TagCustom48h12 => sys::tagCustom48h12_destroy(self.ptr),
            }
        }
    }
}

impl fmt::Display for TagFamily {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for TagFamily {
    type Err = VisionError;

    /// Parse a library family name; case-insensitive, so `tag36h11` and `Tag36H11` both work.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        TagFamily::ALL
            .iter()
            .copied()
            .find(|f| f.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| VisionError::UnknownFamily {
                name: s.to_string(),
                known: TagFamily::ALL
                    .iter()
                    .map(|f| f.name())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for f in TagFamily::ALL {
            assert_eq!(f.name().parse::<TagFamily>().unwrap(), f);
        }
        assert!("tag37h11".parse::<TagFamily>().is_err());
    }

    #[test]
    fn tag36h11_layout_and_bitmap() {
        assert_eq!(TagFamily::Tag36h11.layout().unwrap(), (10, 8));
        assert_eq!(TagFamily::Tag36h11.code_count().unwrap(), 587);
        let b = TagFamily::Tag36h11.bitmap(0).unwrap();
        assert_eq!(b.dimensions(), (10, 10));
        // White outer ring, black border ring.
        assert_eq!(b.get_pixel(0, 0).0[0], 255);
        assert_eq!(b.get_pixel(1, 1).0[0], 0);
        assert_eq!(b.get_pixel(8, 5).0[0], 0);
        assert!(TagFamily::Tag36h11.bitmap(587).is_err());
    }
}
