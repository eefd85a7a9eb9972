//! The paper's Fig. 3: the two frames side by side with the inlier matches drawn.

use opencv::core::{self, Mat, Point, Scalar, Vector};
use opencv::imgproc;

use crate::image::{Image, ImageView, mat_to_image, rgb_to_bgr_mat};
use crate::pipeline::RelativeEstimate;

/// Why the match image could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum DrawError {
    /// The two frames differ in height.
    #[error("frames have different heights ({pred} and {cur} pixels)")]
    Heights {
        /// The predecessor frame's height.
        pred: u32,
        /// The current frame's height.
        cur: u32,
    },
    /// An OpenCV call failed.
    #[error("OpenCV failed while {stage}")]
    OpenCv {
        /// What was being done, e.g. `placing the frames side by side`.
        stage: &'static str,
        /// OpenCV's error, with its code and message.
        #[source]
        source: opencv::Error,
    },
}

fn cv(stage: &'static str) -> impl FnOnce(opencv::Error) -> DrawError {
    move |source| DrawError::OpenCv { stage, source }
}

/// The predecessor's frame (left) and the current frame (right) with every inlier match of
/// `estimate` as a line, coloured along the hue circle by its index, plus a caption.
pub fn draw_matches(
    pred: ImageView<'_>,
    cur: ImageView<'_>,
    estimate: &RelativeEstimate,
) -> Result<Image, DrawError> {
    if pred.height() != cur.height() {
        return Err(DrawError::Heights {
            pred: pred.height(),
            cur: cur.height(),
        });
    }
    let a = rgb_to_bgr_mat(&pred).map_err(cv("converting the predecessor frame"))?;
    let b = rgb_to_bgr_mat(&cur).map_err(cv("converting the current frame"))?;
    let mut both = Mat::default();
    let mut pair: Vector<Mat> = Vector::new();
    pair.push(a);
    pair.push(b);
    core::hconcat(&pair, &mut both).map_err(cv("placing the frames side by side"))?;
    let offset = pred.width() as f32;
    let n = estimate.diagnostics.inlier_pairs.len().max(1);
    let step = (n / 150).max(1); // at most ~150 lines, so the figure stays readable
    for (i, m) in estimate
        .diagnostics
        .inlier_pairs
        .iter()
        .enumerate()
        .step_by(step)
    {
        let [r, g, bl] = match_color(i, n);
        let color = Scalar::new(bl, g, r, 0.0);
        let p = Point::new(m[0].round() as i32, m[1].round() as i32);
        let q = Point::new((m[2] + offset).round() as i32, m[3].round() as i32);
        imgproc::line(&mut both, p, q, color, 1, imgproc::LINE_AA, 0)
            .map_err(cv("drawing a match"))?;
        imgproc::circle(&mut both, p, 3, color, 1, imgproc::LINE_AA, 0)
            .map_err(cv("drawing a keypoint"))?;
        imgproc::circle(&mut both, q, 3, color, 1, imgproc::LINE_AA, 0)
            .map_err(cv("drawing a keypoint"))?;
    }
    let d = &estimate.diagnostics;
    let caption = format!(
        "{} | {} of {} matches | dx {:.2} m  dy {:.2} m  r {:.2} m  theta {:.1} deg",
        d.model,
        d.inliers,
        d.matches,
        estimate.dx,
        estimate.dy,
        estimate.r,
        estimate.theta.to_degrees()
    );
    for (thickness, color) in [
        (4, Scalar::new(0.0, 0.0, 0.0, 0.0)),
        (1, Scalar::new(255.0, 255.0, 255.0, 0.0)),
    ] {
        imgproc::put_text(
            &mut both,
            &caption,
            Point::new(10, 24),
            imgproc::FONT_HERSHEY_SIMPLEX,
            0.6,
            color,
            thickness,
            imgproc::LINE_AA,
            false,
        )
        .map_err(cv("writing the caption"))?;
    }
    mat_to_image(&both).map_err(cv("converting the figure"))
}

/// The colour of match `i` of `n`: `n` steps around the hue circle at full saturation, as
/// `[r, g, b]` in `0.0..=255.0` (the colours [`draw_matches`] draws with, so that other views of
/// the same matches can use the same ones).
pub fn match_color(i: usize, n: usize) -> [f64; 3] {
    let h = i as f64 / n.max(1) as f64 * 6.0;
    let x = 1.0 - ((h % 2.0) - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [255.0 * r, 255.0 * g, 255.0 * b]
}
