//! `frames.jsonl`: one line per recorded frame pair, written by the follower of the active pair
//! (every K rounds of a `vision` run) and read by the viewer.

use serde::{Deserialize, Serialize};

/// One recorded frame pair: the two frames the follower estimated from, what it estimated and
/// the inlier matches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// The round number (from 1), a multiple of the recording's `every`.
    pub round: u64,
    /// The active pair `(i, i+1)`.
    pub pair: [u32; 2],
    /// The agent that estimated (and wrote this record): `i+1`.
    pub agent: u32,
    /// The predecessor's frame, relative to the run folder (`frames/round-RRRRRR.pred.png`).
    pub pred: String,
    /// The agent's own frame, relative to the run folder.
    pub cur: String,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// The predecessor's altimeter reading (from its frame header), metres.
    pub pred_altitude_m: f64,
    /// The estimate `ŷ = q_{i+1} - q_i`, metres; `None` when it failed.
    pub estimate: Option<[f64; 2]>,
    /// Why there is no estimate (`dropout`, `the estimate failed`).
    pub miss: Option<String>,
    /// The true relative position (evaluation only), metres.
    pub truth: [f64; 2],
    /// The model the pipeline chose (`homography`, `essential`), when it succeeded.
    pub model: Option<String>,
    /// Inlier correspondences `[u_pred, v_pred, u_cur, v_cur]`, pixels.
    pub matches: Vec<[f32; 4]>,
    /// The predecessor's camera `[roll, pitch]` when its frame was taken (its frame header's
    /// IMU attitude), degrees; absent when the run's cameras are level.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pred_attitude_deg: Option<[f64; 2]>,
    /// This agent's camera `[roll, pitch]` when its frame was taken, degrees; absent when the
    /// run's cameras are level.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cur_attitude_deg: Option<[f64; 2]>,
    /// Milliseconds the round spent handing the frames over (copying them for the writer).
    pub copy_ms: f64,
    /// Milliseconds the background writer took to encode and write both PNGs.
    pub write_ms: f64,
}

impl FrameRecord {
    /// The estimate's distance from the truth, metres (`None` without an estimate).
    pub fn error_m(&self) -> Option<f64> {
        self.estimate
            .map(|e| (e[0] - self.truth[0]).hypot(e[1] - self.truth[1]))
    }
}
