//! Rendering of the simulated scene by ray casting through a camera model.

pub mod camera_model;
pub mod post;
pub mod raster;
pub mod scene;
pub mod tag36h11;

pub use post::Exposure;
pub use raster::{bounding_roi, Outside, RayModel, RenderSettings, Renderer, Roi};
pub use scene::{Background, Fiducial, FiducialPattern, Scene, TargetBoard};
pub use tag36h11::TagPattern;
