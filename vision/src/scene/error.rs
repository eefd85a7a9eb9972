//! Why a frame could not be rendered or a renderer built. The bottom layer of the renderer:
//! it uses no other scene module.

use std::path::PathBuf;

use crate::attitude::AttitudeError;
use crate::camera::CameraError;
use crate::image::ImageError;

/// Why a frame could not be rendered or a renderer built.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The camera failed [`Camera::validate`](crate::Camera::validate) (resolution, field of view).
    #[error("invalid camera")]
    Camera(#[source] CameraError),
    /// The pose failed [`Pose::validate`](crate::Pose::validate) (not finite, altitude ≤ 0).
    #[error("invalid pose")]
    Pose(#[source] CameraError),
    /// A weather field is out of range.
    #[error("weather `{field}` = {value} is out of range: expected {min}..={max}")]
    Weather {
        /// The field's name (`fog`, `sun`, `noise`).
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// Smallest valid value.
        min: f64,
        /// Largest valid value.
        max: f64,
    },
    /// The output buffer does not fit the camera.
    #[error("output buffer has {len} bytes, a {width}x{height} RGB frame needs {expected}")]
    BufferSize {
        /// The camera's width, pixels.
        width: u32,
        /// The camera's height, pixels.
        height: u32,
        /// Length of the buffer given, bytes.
        len: usize,
        /// Length of one RGB8 frame of the camera, bytes.
        expected: usize,
    },
    /// The orthophoto of an `image` environment could not be read.
    #[error("cannot load the orthophoto of the image environment")]
    Orthophoto(#[source] ImageError),
    /// `metres_per_pixel` of an `image` environment is not a positive finite number.
    #[error("image environment {}: metres_per_pixel = {value} is invalid: expected a positive number", path.display())]
    MetresPerPixel {
        /// The orthophoto's file.
        path: PathBuf,
        /// The rejected value.
        value: f64,
    },
    /// The frame sees more ground than the renderer bakes for one frame (the camera is too high
    /// or its field of view too wide for the baked texture's resolution).
    #[error(
        "camera at altitude {altitude} m sees a {width:.0} m x {height:.0} m footprint ({tiles} tiles of {side} m): at most {max} tiles are baked per frame; lower the altitude or the field of view"
    )]
    FootprintTooLarge {
        /// The camera's altitude above the datum, metres.
        altitude: f64,
        /// Footprint east-west extent, metres.
        width: f64,
        /// Footprint north-south extent, metres.
        height: f64,
        /// Tiles the footprint needs.
        tiles: usize,
        /// Tile side, metres.
        side: f64,
        /// Most tiles baked for one frame.
        max: usize,
    },
    /// The camera is at or below the surface it should look down at.
    #[error("camera at altitude {altitude} m is not above the surface ({surface} m) at ({x}, {y})")]
    BelowSurface {
        /// The camera's east coordinate, metres.
        x: f64,
        /// The camera's north coordinate, metres.
        y: f64,
        /// The camera's altitude above the datum, metres.
        altitude: f64,
        /// Highest surface under the camera.
        surface: f64,
    },
    /// The camera's attitude failed [`Attitude::validate`](crate::Attitude::validate).
    #[error("invalid camera attitude")]
    Attitude(#[source] AttitudeError),
}
