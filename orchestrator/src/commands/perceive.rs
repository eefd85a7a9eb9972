//! `swarm perceive`: the relative position of the current drone from two downward frames.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vision::{Attitude, Attitudes, Camera, Features, Headings, Image, Pipeline, PipelineOptions};

use super::CommandResult;

/// Arguments of `swarm perceive`.
#[derive(Debug, clap::Args)]
pub struct PerceiveArgs {
    /// The predecessor's frame.
    pub pred: PathBuf,
    /// The current drone's frame.
    pub cur: PathBuf,
    /// Height of the predecessor's camera above the ground it sees, metres.
    #[arg(long)]
    pub altitude: f64,
    /// Heading of both drones (or of the predecessor, with --cur-heading), degrees
    /// counter-clockwise from east.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub heading: f64,
    /// Heading of the current drone, degrees (default: --heading).
    #[arg(long, allow_hyphen_values = true)]
    pub cur_heading: Option<f64>,
    /// Feature detector.
    #[arg(long, default_value = "orb", value_parser = super::cli::DETECTORS.to_vec())]
    pub detector: String,
    /// Matcher: brute force or FLANN.
    #[arg(long, default_value = "bf", value_parser = ["bf", "flann"])]
    pub matcher: String,
    /// Two-view model (`auto` picks by the scene).
    #[arg(long, default_value = "auto", value_parser = ["auto", "homography", "essential"])]
    pub model: String,
    /// Solve the camera rotation from the frames instead of fixing it to the headings' level
    /// turn (for photographs whose cameras are not level; the headings still check its yaw).
    #[arg(long)]
    pub free_rotation: bool,
    /// The predecessor camera's roll when its frame was taken (the IMU's), degrees, positive
    /// right side down. Any of the four attitude options turns on the de-rotation of the
    /// matched points to level cameras (`PipelineOptions::use_attitude`).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub pred_roll_deg: f64,
    /// The predecessor camera's pitch, degrees, positive nose up.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub pred_pitch_deg: f64,
    /// The current camera's roll, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub cur_roll_deg: f64,
    /// The current camera's pitch, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub cur_pitch_deg: f64,
    /// Horizontal field of view of the camera, degrees.
    #[arg(long, default_value_t = 90.0)]
    pub hfov: f64,
    /// Print the estimate as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the two frames side by side with the inlier matches drawn.
    #[arg(long)]
    pub draw: Option<PathBuf>,
    /// Also report what a round between two hosts would send instead of the predecessor's
    /// frame: the bytes of its encoded features (`Features::encode`) against the raw RGB
    /// frame, and whether the estimate from the decoded packet is the same, bit for bit.
    #[arg(long)]
    pub wire_bytes: bool,
}

/// What `--wire-bytes` measured.
struct Wire {
    keypoints: usize,
    packet_bytes: usize,
    frame_bytes: usize,
    same_estimate: bool,
}

impl Wire {
    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "keypoints": self.keypoints,
            "packet_bytes": self.packet_bytes,
            "frame_bytes": self.frame_bytes,
            "same_estimate": self.same_estimate,
        })
    }
}

/// Encodes the predecessor's features as its host would send them, decodes them as the
/// follower's host would, and estimates from them.
fn wire(
    pipeline: &mut Pipeline,
    pred: &Image,
    cur: &Image,
    inputs: (&Camera, f64, Headings, Attitudes),
    from_frames: &vision::RelativeEstimate,
) -> anyhow::Result<Wire> {
    let (camera, altitude, headings, attitudes) = inputs;
    let packet = pipeline
        .features(pred.view())
        .context("detecting the predecessor's features")?
        .encode();
    let sent = Features::decode(&packet).context("decoding the predecessor's feature packet")?;
    let own = pipeline
        .features(cur.view())
        .context("detecting the current frame's features")?;
    let same_estimate = match pipeline
        .estimate_with_attitudes(&sent, &own, camera, altitude, headings, attitudes)
    {
        Ok(e) => {
            e.dx.to_bits() == from_frames.dx.to_bits()
                && e.dy.to_bits() == from_frames.dy.to_bits()
                && e.diagnostics == from_frames.diagnostics
        }
        Err(_) => false,
    };
    Ok(Wire {
        keypoints: sent.len(),
        packet_bytes: packet.len(),
        frame_bytes: camera.rgb_len(),
        same_estimate,
    })
}

/// The cameras' attitudes given by `--{pred,cur}-{roll,pitch}-deg`, or `None` when all four
/// are 0 (level cameras, no de-rotation); an angle that is not finite or beyond the renderer's
/// ±30° is an error naming its option.
fn attitudes(args: &PerceiveArgs) -> anyhow::Result<Option<Attitudes>> {
    let given = [
        ("--pred-roll-deg", args.pred_roll_deg),
        ("--pred-pitch-deg", args.pred_pitch_deg),
        ("--cur-roll-deg", args.cur_roll_deg),
        ("--cur-pitch-deg", args.cur_pitch_deg),
    ];
    for (flag, v) in given {
        if !v.is_finite() || v.abs() > vision::attitude::MAX_TILT_DEG {
            anyhow::bail!(
                "{flag} {v}: expected a finite angle within ±{} degrees",
                vision::attitude::MAX_TILT_DEG
            );
        }
    }
    if given.iter().all(|(_, v)| *v == 0.0) {
        return Ok(None);
    }
    Ok(Some(Attitudes {
        pred: Attitude::from_degrees(args.pred_roll_deg, args.pred_pitch_deg),
        cur: Attitude::from_degrees(args.cur_roll_deg, args.cur_pitch_deg),
    }))
}

/// Runs `swarm perceive`.
pub fn run(args: &PerceiveArgs) -> CommandResult {
    let attitudes = attitudes(args)?;
    let pred = Image::load(&args.pred)
        .with_context(|| format!("predecessor frame {}", args.pred.display()))?;
    let cur =
        Image::load(&args.cur).with_context(|| format!("current frame {}", args.cur.display()))?;
    if (pred.width(), pred.height()) != (cur.width(), cur.height()) {
        anyhow::bail!(
            "frames differ in size: {} is {}x{}, {} is {}x{}",
            args.pred.display(),
            pred.width(),
            pred.height(),
            args.cur.display(),
            cur.width(),
            cur.height()
        );
    }
    let camera = Camera::new(pred.width(), pred.height(), args.hfov).context("--hfov")?;
    let options = PipelineOptions {
        use_attitude: attitudes.is_some(),
        detector: args.detector.parse().context("--detector")?,
        matcher: args.matcher.parse().context("--matcher")?,
        model: args.model.parse().context("--model")?,
        known_rotation: !args.free_rotation,
        ..PipelineOptions::default()
    };
    let headings = Headings {
        pred_rad: args.heading.to_radians(),
        cur_rad: args.cur_heading.unwrap_or(args.heading).to_radians(),
    };
    let mut pipeline = Pipeline::new(&options).context("creating the pipeline")?;
    let estimate = pipeline
        .estimate_tilted(
            pred.view(),
            cur.view(),
            &camera,
            args.altitude,
            headings,
            attitudes.unwrap_or(Attitudes::LEVEL),
        )
        .with_context(|| {
            format!(
                "estimating the relative position from {} and {}",
                args.pred.display(),
                args.cur.display()
            )
        })?;
    if let Some(path) = &args.draw {
        let figure = vision::draw_matches(pred.view(), cur.view(), &estimate)
            .context("drawing the matches")?;
        figure
            .save(path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let wire = if args.wire_bytes {
        let inputs = (
            &camera,
            args.altitude,
            headings,
            attitudes.unwrap_or(Attitudes::LEVEL),
        );
        Some(wire(&mut pipeline, &pred, &cur, inputs, &estimate)?)
    } else {
        None
    };
    let d = &estimate.diagnostics;
    if args.json {
        let mut value = serde_json::to_value(&estimate).context("serialising the estimate")?;
        if let Some(obj) = value.get_mut("diagnostics").and_then(|v| v.as_object_mut()) {
            obj.remove("inlier_pairs");
            // `rejected` says which model was tried first and why it failed; `fallback` says
            // whether that happened, for readers that only want to know.
            obj.insert("fallback".into(), d.rejected.is_some().into());
        }
        if let (Some(obj), Some(a)) = (value.as_object_mut(), attitudes) {
            // The attitudes the matched points were de-rotated by, as given.
            obj.insert(
                "attitudes_deg".into(),
                serde_json::json!({
                    "pred": { "roll": a.pred.roll_rad.to_degrees(), "pitch": a.pred.pitch_rad.to_degrees() },
                    "cur": { "roll": a.cur.roll_rad.to_degrees(), "pitch": a.cur.pitch_rad.to_degrees() },
                }),
            );
        }
        if let (Some(obj), Some(w)) = (value.as_object_mut(), &wire) {
            obj.insert("wire".into(), w.json());
        }
        println!(
            "{}",
            serde_json::to_string_pretty(&value).context("serialising the estimate")?
        );
    } else {
        println!(
            "dx {:.3} m  dy {:.3} m  r {:.3} m  theta {:.2}° ({:.4} rad, in [0, 2π))",
            estimate.dx,
            estimate.dy,
            estimate.r,
            estimate.theta.to_degrees(),
            estimate.theta
        );
        println!(
            "model {}  keypoints {}/{}  matches {}  inliers {}  R_H {}  relative yaw {:.2}°",
            d.model,
            d.keypoints_pred,
            d.keypoints_cur,
            d.matches,
            d.inliers,
            d.homography_score_ratio
                .map_or("-".to_string(), |r| format!("{r:.3}")),
            d.rotation_rad.to_degrees()
        );
        if let Some(rejected) = &d.rejected {
            println!("fallback: {rejected}, so the {} was used", d.model);
        }
        if let Some(w) = &wire {
            println!(
                "wire: the predecessor's {} features are {} bytes against its {}-byte frame ({:.1} %); estimate from the decoded packet {}",
                w.keypoints,
                w.packet_bytes,
                w.frame_bytes,
                100.0 * w.packet_bytes as f64 / w.frame_bytes as f64,
                if w.same_estimate {
                    "identical"
                } else {
                    "DIFFERENT"
                }
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
