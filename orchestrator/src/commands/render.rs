//! `swarm render`: the frame a drone's downward camera sees at a pose.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use vision::{Attitude, Camera, Environment, Pose, Renderer, Weather};

use super::CommandResult;

/// Arguments of `swarm render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// Environment (`image`: then give --image and --mpp).
    #[arg(long, default_value = "neighborhood", value_parser = super::cli::ENVIRONMENTS.to_vec())]
    pub env: String,
    /// Orthophoto of the `image` environment.
    #[arg(long)]
    pub image: Option<PathBuf>,
    /// Metres per orthophoto pixel of the `image` environment.
    #[arg(long, default_value_t = 0.08)]
    pub mpp: f64,
    /// Fog level (0 = clear; the paper's range is 0 to 0.05).
    #[arg(long, default_value_t = 0.0)]
    pub fog: f64,
    /// Sun brightness (1 = nominal).
    #[arg(long, default_value_t = 1.0)]
    pub sun: f64,
    /// Sensor noise standard deviation, 8-bit levels.
    #[arg(long, default_value_t = 1.5)]
    pub noise: f64,
    /// East position, metres.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub x: f64,
    /// North position, metres.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub y: f64,
    /// Altitude above the datum, metres.
    #[arg(long, default_value_t = 12.0)]
    pub altitude: f64,
    /// Heading, degrees counter-clockwise from east.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub heading: f64,
    /// Camera roll, degrees, positive right side down (a camera fixed to the body, no gimbal).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub roll_deg: f64,
    /// Camera pitch, degrees, positive nose up (the camera then looks ahead of nadir).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub pitch_deg: f64,
    /// Seed of the environment's layout and the sensor noise.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Image width, pixels.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Horizontal field of view, degrees.
    #[arg(long, default_value_t = 90.0)]
    pub hfov: f64,
    /// Output file (.png or .jpg).
    #[arg(short, long)]
    pub output: PathBuf,
}

/// Parses `--env` (with `--image`/`--mpp` for `image`).
pub(crate) fn environment(
    env: &str,
    image: Option<&PathBuf>,
    mpp: f64,
) -> anyhow::Result<Environment> {
    if env == "image" {
        let Some(path) = image else {
            bail!("--env image needs --image PATH (an orthophoto) and --mpp METRES_PER_PIXEL");
        };
        return Ok(Environment::Image {
            path: path.clone(),
            metres_per_pixel: mpp,
        });
    }
    env.parse::<Environment>()
        .with_context(|| format!("--env {env}"))
}

/// Runs `swarm render`.
pub fn run(args: &RenderArgs) -> CommandResult {
    let env = environment(&args.env, args.image.as_ref(), args.mpp)?;
    let camera =
        Camera::new(args.width, args.height, args.hfov).context("--width/--height/--hfov")?;
    let pose = Pose::new(args.x, args.y, args.altitude, args.heading.to_radians());
    let weather = Weather {
        fog: args.fog,
        sun: args.sun,
        noise: args.noise,
    };
    let attitude = Attitude::from_degrees(args.roll_deg, args.pitch_deg);
    let renderer =
        Renderer::new(&env, args.seed).with_context(|| format!("building the {env} renderer"))?;
    let frame = renderer
        .render_tilted(&camera, &pose, &attitude, &weather)
        .with_context(|| {
            format!(
                "rendering {env} at x={} y={} altitude={} heading={}° roll={}° pitch={}° (--roll-deg/--pitch-deg)",
                args.x, args.y, args.altitude, args.heading, args.roll_deg, args.pitch_deg
            )
        })?;
    frame
        .save(&args.output)
        .with_context(|| format!("writing {}", args.output.display()))?;
    tracing::info!(env = %env, x = args.x, y = args.y, altitude = args.altitude, heading_deg = args.heading, roll_deg = args.roll_deg, pitch_deg = args.pitch_deg, fog = args.fog, seed = args.seed, output = %args.output.display(), "frame rendered");
    println!(
        "{}: {env}, {}x{}, x {} m, y {} m, altitude {} m, heading {}°, roll {}°, pitch {}°, fog {}, seed {}",
        args.output.display(),
        args.width,
        args.height,
        args.x,
        args.y,
        args.altitude,
        args.heading,
        args.roll_deg,
        args.pitch_deg,
        args.fog,
        args.seed
    );
    Ok(ExitCode::SUCCESS)
}
