//! Link the image helpers of the AprilTag C library.
//!
//! `apriltag-sys` links `libapriltag` (found through pkg-config). Debian and Ubuntu split the
//! library: `libapriltag.so` holds the detector and the families, while the `image_u8_*`
//! helpers the `apriltag` crate calls (`image_u8_create_stride`, `image_u8_destroy`, ...) live in
//! `libapriltag-utils.so` (package `libapriltag-dev`). Set `VISION_APRILTAG_NO_UTILS=1` when the
//! library comes from elsewhere with everything in one `libapriltag` (for example when
//! `apriltag-sys` builds it from source with `APRILTAG_SYS_METHOD=raw,static`).

fn main() {
    println!("cargo:rerun-if-env-changed=VISION_APRILTAG_NO_UTILS");
    if std::env::var_os("VISION_APRILTAG_NO_UTILS").is_none() {
        println!("cargo:rustc-link-lib=dylib=apriltag-utils");
    }
}
