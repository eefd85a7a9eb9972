//! The agent's camera for the `vision` perception model: it renders the downward frame seen at
//! the body's true pose (straight into the shared-memory loan when the frame is only
//! published), and estimates the relative position to the predecessor from the predecessor's
//! frame and its own with the `vision` pipeline (feature matching and relative pose).
//!
//! The predecessor's frame header carries its altimeter reading (its height above the ground
//! it sees); the estimate uses that and the IMU headings (all 0: world-aligned), never the
//! predecessor's true position.

use crate::config::VisionSpec;
use crate::motion::Vec2;
use crate::perception::Miss;
use broker_free_ipc::{FrameGeometry, PixelFormat};
use rand::Rng;
use vision::{Headings, ImageView, Pipeline, Pose, Renderer};

/// The camera could not be set up or render.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// The renderer could not be built (e.g. an unreadable ground image).
    #[error("cannot build the renderer")]
    Renderer(#[source] vision::RenderError),
    /// The pipeline's options are invalid.
    #[error("invalid pipeline options")]
    Pipeline(#[source] vision::EstimateError),
    /// Rendering a frame failed (e.g. the camera is below the terrain).
    #[error("cannot render the frame at ({x}, {y})")]
    Render {
        /// Position x.
        x: f64,
        /// Position y.
        y: f64,
        /// The renderer's error.
        #[source]
        source: vision::RenderError,
    },
    /// The dropout probability is not in `[0, 1]`.
    #[error("perception.dropout = {0}: expected a probability in [0, 1]")]
    Dropout(f64),
}

/// The camera of one agent.
pub struct Camera {
    spec: VisionSpec,
    altitude_m: f64,
    dropout: f64,
    renderer: Renderer,
    pipeline: Pipeline,
    own: Vec<u8>,
    /// Estimates that failed in the pipeline (not dropouts).
    pub failures: u64,
}

impl std::fmt::Debug for Camera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Camera")
            .field("camera", &self.spec.camera)
            .field("environment", &self.spec.environment)
            .finish_non_exhaustive()
    }
}

impl Camera {
    /// A camera for `spec` flying at `altitude_m`, with a `dropout` probability.
    pub fn new(spec: &VisionSpec, altitude_m: f64, dropout: f64) -> Result<Self, CameraError> {
        if !(dropout.is_finite() && (0.0..=1.0).contains(&dropout)) {
            return Err(CameraError::Dropout(dropout));
        }
        let renderer =
            Renderer::new(&spec.environment, spec.seed).map_err(CameraError::Renderer)?;
        let pipeline = Pipeline::new(&spec.pipeline).map_err(CameraError::Pipeline)?;
        Ok(Self {
            spec: spec.clone(),
            altitude_m,
            dropout,
            renderer,
            pipeline,
            own: vec![0; spec.camera.rgb_len()],
            failures: 0,
        })
    }

    /// Bytes of one frame.
    pub fn frame_bytes(&self) -> usize {
        self.spec.camera.rgb_len()
    }

    /// The frame geometry (RGB8, row-major).
    pub fn geometry(&self) -> FrameGeometry {
        FrameGeometry {
            width: self.spec.camera.width,
            height: self.spec.camera.height,
            pixel_format: PixelFormat::RGB8,
        }
    }

    fn pose(&self, position: Vec2) -> Pose {
        Pose {
            x: position[0],
            y: position[1],
            altitude: self.altitude_m,
            heading_rad: 0.0,
        }
    }

    /// The altimeter reading at `position`: height above the ground in view.
    pub fn altimeter(&self, position: Vec2) -> f64 {
        self.renderer
            .altitude_above_ground(&self.spec.camera, &self.pose(position))
    }

    /// Renders the frame seen at `position` into `pixels` (e.g. a shared-memory loan).
    pub fn render_into(&mut self, position: Vec2, pixels: &mut [u8]) -> Result<(), CameraError> {
        let pose = self.pose(position);
        self.renderer
            .render_into(&self.spec.camera, &pose, &self.spec.weather, pixels)
            .map_err(|source| CameraError::Render {
                x: position[0],
                y: position[1],
                source,
            })
    }

    /// This agent's own frame as last rendered by [`Camera::render_own`].
    pub fn own_frame(&self) -> &[u8] {
        &self.own
    }

    /// Renders this agent's own frame at `position` (before the predecessor's frame arrives,
    /// so the two renderings overlap in time).
    pub fn render_own(&mut self, position: Vec2) -> Result<(), CameraError> {
        let pose = self.pose(position);
        let _s = tracing::info_span!("render_own").entered();
        self.renderer
            .render_into(&self.spec.camera, &pose, &self.spec.weather, &mut self.own)
            .map_err(|source| CameraError::Render {
                x: position[0],
                y: position[1],
                source,
            })
    }

    /// Estimates `ŷ = q_self - q_pred` from the predecessor's frame (taken with altimeter
    /// reading `pred_altitude`) and this agent's own frame (see [`Camera::render_own`]).
    pub fn estimate(
        &mut self,
        predecessor: &[u8],
        pred_altitude: f64,
        rng: &mut impl Rng,
    ) -> Result<Vec2, Miss> {
        if self.dropout > 0.0 && rng.random::<f64>() < self.dropout {
            return Err(Miss::Dropout);
        }
        let (w, h) = (self.spec.camera.width, self.spec.camera.height);
        let result = match (
            ImageView::new(w, h, predecessor),
            ImageView::new(w, h, &self.own),
        ) {
            (Ok(pred), Ok(cur)) => {
                let _s = tracing::info_span!("match").entered();
                self.pipeline
                    .estimate(
                        pred,
                        cur,
                        &self.spec.camera,
                        pred_altitude,
                        Headings::same(0.0),
                    )
                    .map(|e| [e.dx, e.dy])
                    .map_err(|e| {
                        tracing::debug!(error = %e, "vision estimate failed");
                        Miss::Failed
                    })
            }
            _ => Err(Miss::Failed),
        };
        if result == Err(Miss::Failed) {
            self.failures += 1;
        }
        result
    }
}
