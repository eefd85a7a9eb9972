//! The agent's one error type: everything that ends an agent process with an error.

use crate::camera::{CameraError, FrameRecorderError};
use crate::noise::PerceptionBuildError;
use broker_free_ipc::frame::{
    FrameLoanError, FramePublisherOpenError, FrameReceiveError, FrameSendError,
};
use broker_free_ipc::{NodeOpenError, PortOpenError, ReceiveError, SendError};

/// Why an agent stopped with an error (the binary prints the chain and exits with status 2).
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The configuration is inconsistent (names the key and the value).
    #[error("configuration: {0}")]
    Config(String),
    /// The run's perception model has an invalid parameter.
    #[error("perception model")]
    Perception(#[from] PerceptionBuildError),
    /// The `vision` camera could not be built or could not render a frame.
    #[error("camera")]
    Camera(#[from] CameraError),
    /// Joining the run failed.
    #[error("cannot join the run")]
    Open(#[from] NodeOpenError),
    /// A message port could not be opened.
    #[error("cannot open a port")]
    Port(#[from] PortOpenError),
    /// The publisher of this agent's own camera frames could not be opened.
    #[error("cannot open the frame publisher")]
    FramePort(#[from] FramePublisherOpenError),
    /// Sending a message failed.
    #[error("cannot send")]
    Send(#[from] SendError),
    /// Receiving a message failed.
    #[error("cannot receive")]
    Receive(#[from] ReceiveError),
    /// Waiting on several ports at once failed.
    #[error("cannot wait for messages")]
    Wait(#[from] broker_free_ipc::wait::WaitError),
    /// Loaning a frame buffer failed.
    #[error("cannot loan a frame")]
    FrameLoan(#[from] FrameLoanError),
    /// Sending a frame failed.
    #[error("cannot send a frame")]
    FrameSend(#[from] FrameSendError),
    /// Receiving a frame failed.
    #[error("cannot receive a frame")]
    FrameReceive(#[from] FrameReceiveError),
    /// The commanded displacement is not finite (a move no drone can fly).
    #[error("round {round}: displacement ({dx}, {dy}) is not finite")]
    Move {
        /// The round (from 1) whose displacement was not finite; the agent did not move.
        round: u64,
        /// Its x component, metres.
        dx: f64,
        /// Its y component, metres.
        dy: f64,
    },
    /// Recording frames could not start.
    #[error("frame recording")]
    Frames(#[from] FrameRecorderError),
}
