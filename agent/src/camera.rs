//! The agent's camera for the `vision` perception model: renders its downward frame at its true
//! pose straight into the shared-memory loan, and estimates the relative position from the
//! predecessor's frame and its own with the `vision` pipeline.

use crate::config::VisionSpec;
use crate::motion::Vec2;
use crate::perception::Miss;
use broker_free_ipc::{FrameGeometry, PixelFormat};
use rand::Rng;

/// The camera could not be set up or render.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// The vision perception model is not wired into the agent in this build.
    #[error("the vision perception model is not available in this build of the agent")]
    NotAvailable,
}

/// The camera of one agent.
#[derive(Debug)]
pub struct Camera {
    width: u32,
    height: u32,
}

impl Camera {
    /// A camera for `spec` at `altitude_m`.
    pub fn new(_spec: &VisionSpec, _altitude_m: f64, _dropout: f64) -> Result<Self, CameraError> {
        Err(CameraError::NotAvailable)
    }

    /// Bytes of one frame.
    pub fn frame_bytes(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    /// The frame geometry.
    pub fn geometry(&self) -> FrameGeometry {
        FrameGeometry {
            width: self.width,
            height: self.height,
            pixel_format: PixelFormat::BGR8,
        }
    }

    /// Renders the frame seen at `position` into `pixels`.
    pub fn render_into(&mut self, _position: Vec2, _pixels: &mut [u8]) -> Result<(), CameraError> {
        Err(CameraError::NotAvailable)
    }

    /// Estimates the relative position from the predecessor's frame and this agent's own.
    pub fn estimate(
        &mut self,
        _predecessor: &[u8],
        _position: Vec2,
        _rng: &mut impl Rng,
    ) -> Result<Vec2, Miss> {
        Err(Miss::Failed)
    }
}
