//! Rendering of the simulated scene by ray casting through a camera model.

pub mod tag36h11;
