//! Vision for the swarm: a downward pinhole camera, a renderer of environments
//! (`neighborhood`, `mountains`, `karst`, `image`) with fog and light, and the OpenCV pipeline
//! that estimates the relative position of a drone with respect to its predecessor. "The paper"
//! in these docs is *Assuring Safety of Vision-Based Swarm Formation Control*.
//!
//! Conventions (see [`camera`]): world `x` east, `y` north, heading counter-clockwise from east;
//! the result of the pipeline is `q_cur - q_pred` in world axes with `θ ∈ [0, 2π)`.
//!
//! ```no_run
//! use vision::{Camera, Environment, Headings, PipelineOptions, Pose, Renderer, Weather};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let camera = Camera::default(); // 640x480, 90° horizontal field of view
//! let renderer = Renderer::new(&Environment::Neighborhood, 7)?;
//! let pred = Pose::new(0.0, 0.0, 12.0, 0.0);
//! let cur = Pose::new(4.0, 3.0, 12.0, 0.0); // 4 m east, 3 m north of its predecessor
//! let a = renderer.render(&camera, &pred, &Weather::default())?;
//! let b = renderer.render(&camera, &cur, &Weather::default())?;
//! let altitude = renderer.altitude_above_ground(&camera, &pred);
//! let est = vision::estimate_relative(a.view(), b.view(), &camera, altitude,
//!     Headings::same(0.0), &PipelineOptions::default())?;
//! assert!((est.r - 5.0).abs() < 0.1);
//! # Ok(()) }
//! ```

/// The camera's tilt (roll, pitch) and its pure-rotation homography.
pub mod attitude;
/// The pinhole camera and the drone pose.
pub mod camera;
/// The paper's Fig. 3: frames side by side with the inlier matches.
pub mod draw;
/// Owned and borrowed RGB8 images, PNG input and output.
pub mod image;
mod noise;
/// Feature detection, matching, two-view geometry and metric scale.
pub mod pipeline;
/// Environments, weather and the renderer.
pub mod scene;

pub use attitude::{Attitude, AttitudeError};
pub use camera::{Camera, CameraError, Pose};
pub use draw::{DrawError, draw_matches, match_color};
pub use image::{Image, ImageError, ImageView};
pub use pipeline::{
    Attitudes, DecodeError, Degeneracy, Detector, Diagnostics, EstimateError, Features, Frame,
    Headings, Matcher, Model, ModelChoice, Pipeline, PipelineOptions, Rejected, Rejection,
    RelativeEstimate, bearing, estimate_relative, wrap_pi,
};
pub use scene::{Environment, RenderError, Renderer, Weather};

/// The version of the OpenCV library the pipeline runs on (e.g. `4.6.0`), as OpenCV reports it;
/// `unknown` when it cannot say.
pub fn opencv_library_version() -> String {
    opencv::core::get_version_string().unwrap_or_else(|_| "unknown".to_owned())
}
