//! Raw form → validated [`Scenario`], one function per section. Sections are read in file
//! order, so the first error reported is the first bad key a reader meets.

use super::formation::formation;
use super::initial::initial;
use super::keys::Keys;
use super::raw::{
    RawEnvironment, RawMotion, RawPerception, RawQuantizer, RawRun, RawSafety, RawScenario,
    RawSwarm,
};
use super::vehicle::vehicle;
use super::{
    DEFAULT_FRAMES_EVERY_VISION, DEFAULT_GEOFENCE_PER_D_MAX, DEFAULT_MAX_FAILED_ROUNDS,
    EnvironmentSection, OnUnsafe, Perception, PerceptionModel, Run, Safety, Scenario,
    ScenarioError, SwarmSection,
};
use controller::{AngleUpdate, LogPolarQuantizer, Omega};
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use swarm_protocol::motion::PathKind;

/// Validates `raw`; relative paths are resolved against `base_dir`, and a scenario without
/// `name` is named after the file's `stem`.
pub(super) fn scenario(
    keys: &Keys<'_>,
    raw: RawScenario,
    base_dir: PathBuf,
    stem: Option<&OsStr>,
) -> Result<Scenario, ScenarioError> {
    let name = name(keys, raw.name, stem)?;
    let seed = raw.seed.unwrap_or(0);
    let swarm = swarm(keys, raw.swarm)?;
    let (quantizer, omega, angle_update) = quantizer(keys, raw.quantizer)?;
    let safety = safety(keys, raw.safety)?;
    let formation = formation(keys, raw.formation, &quantizer, swarm.followers)?;
    let initial = initial(keys, raw.initial, &quantizer, &formation, safety, seed)?;
    let perception = perception(keys, raw.perception, &base_dir)?;
    let environment = environment(keys, raw.environment, &base_dir)?;
    let motion = motion(keys, raw.motion)?;
    let run = run(keys, raw.run, perception.model)?;
    let lock_step = run.schedule != controller::Schedule::Async;
    let vision = perception.model == super::PerceptionModel::Vision;
    let vehicle = vehicle(
        keys,
        raw.vehicle,
        seed,
        (swarm.altitude_m, vision),
        safety,
        lock_step,
    )?;
    Ok(Scenario {
        origin: keys.origin.to_string(),
        base_dir,
        name,
        seed,
        swarm,
        quantizer,
        omega,
        angle_update,
        safety,
        formation,
        initial,
        perception,
        environment,
        motion,
        run,
        vehicle,
        overrides: Vec::new(),
    })
}

fn name(
    keys: &Keys<'_>,
    name: Option<String>,
    stem: Option<&OsStr>,
) -> Result<String, ScenarioError> {
    match name {
        Some(n) if n.trim().is_empty() => Err(keys.err("name", "\"\"", "a non-empty string")),
        Some(n) => Ok(n),
        None => Ok(stem
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "default".to_string())),
    }
}

fn swarm(keys: &Keys<'_>, s: RawSwarm) -> Result<SwarmSection, ScenarioError> {
    let followers = keys.int(
        "swarm.followers",
        s.followers,
        8,
        2..=Scenario::MAX_FOLLOWERS as i64,
    )? as usize;
    Ok(SwarmSection {
        followers,
        altitude_m: keys.num(
            "swarm.altitude_m",
            s.altitude_m,
            12.0,
            |x| x > 0.0,
            "a number > 0 (metres)",
        )?,
        speed_mps: keys.num(
            "swarm.speed_mps",
            s.speed_mps,
            5.0,
            |x| x > 0.0,
            "a number > 0 (metres per second)",
        )?,
        attitude_sigma_deg: keys.num(
            "swarm.attitude_sigma_deg",
            s.attitude_sigma_deg,
            0.0,
            |x| (0.0..=MAX_ATTITUDE_SIGMA_DEG).contains(&x),
            "a number in [0, 10] (degrees: each frame's roll and pitch ~ N(0, σ))",
        )?,
    })
}

/// The largest `swarm.attitude_sigma_deg`: 3σ stays inside the renderer's ±30° tilt.
const MAX_ATTITUDE_SIGMA_DEG: f64 = 10.0;

fn quantizer(
    keys: &Keys<'_>,
    q: RawQuantizer,
) -> Result<(LogPolarQuantizer, Omega, AngleUpdate), ScenarioError> {
    let a = keys.num(
        "quantizer.step_radius",
        q.step_radius,
        1.25,
        |x| x > 1.0,
        "a number > 1",
    )?;
    let m = keys.int(
        "quantizer.sectors",
        q.sectors,
        16,
        2..=i64::from(LogPolarQuantizer::MAX_SECTORS),
    )? as u32;
    let quantizer = LogPolarQuantizer::new(a, m)
        .map_err(|e| keys.err("quantizer", format!("a={a}, M={m}"), &e.to_string()))?;
    const OMEGA_RANGE: &str = "a number in the open interval (0.5, 0.75)";
    let w = keys.num(
        "quantizer.omega",
        q.omega,
        0.6,
        |x| x > 0.5 && x < 0.75,
        OMEGA_RANGE,
    )?;
    let omega = Omega::new(w).map_err(|_| keys.err("quantizer.omega", w, OMEGA_RANGE))?;
    let angle_update = keys.named(
        "quantizer.angle_update",
        q.angle_update.as_deref(),
        AngleUpdate::ShortestArc,
        &[AngleUpdate::Paper, AngleUpdate::ShortestArc],
    )?;
    Ok((quantizer, omega, angle_update))
}

fn safety(keys: &Keys<'_>, s: RawSafety) -> Result<Safety, ScenarioError> {
    let d_min = keys.num(
        "safety.d_min",
        s.d_min,
        2.0,
        |x| x > 0.0,
        "a number > 0 (metres)",
    )?;
    let d_max = keys.num(
        "safety.d_max",
        s.d_max,
        20.0,
        |x| x > d_min,
        &format!("a number > safety.d_min = {d_min} (metres)"),
    )?;
    let geofence_m = keys.num(
        "safety.geofence_m",
        s.geofence_m,
        DEFAULT_GEOFENCE_PER_D_MAX * d_max,
        |x| x > d_max,
        &format!("a number > safety.d_max = {d_max} (metres)"),
    )?;
    Ok(Safety {
        d_min,
        d_max,
        geofence_m,
    })
}

/// `path` (already resolved against the scenario's folder), which must name an existing file.
fn require_file(
    keys: &Keys<'_>,
    key: &str,
    path: Option<&Path>,
    missing: &str,
    not_a_file: &str,
) -> Result<PathBuf, ScenarioError> {
    match path {
        None => Err(keys.err(key, "(missing)", missing)),
        Some(f) if !f.is_file() => Err(keys.err(key, format!("\"{}\"", f.display()), not_a_file)),
        Some(f) => Ok(f.to_path_buf()),
    }
}

fn perception(
    keys: &Keys<'_>,
    p: RawPerception,
    base_dir: &Path,
) -> Result<Perception, ScenarioError> {
    let model = keys.choice(
        "perception.model",
        p.model.as_deref(),
        PerceptionModel::Contract,
        &PerceptionModel::ALL,
        PerceptionModel::name,
    )?;
    let file = p.file.map(|f| base_dir.join(f));
    if model == PerceptionModel::Empirical {
        require_file(
            keys,
            "perception.file",
            file.as_deref(),
            "a calibration CSV path when perception.model = \"empirical\"",
            "an existing CSV file (relative to the scenario file)",
        )?;
    }
    Ok(Perception {
        model,
        dropout: keys.num(
            "perception.dropout",
            p.dropout,
            0.0,
            |x| (0.0..=1.0).contains(&x),
            "a probability in [0, 1]",
        )?,
        sigma_r0: keys.num(
            "perception.sigma_r0",
            p.sigma_r0,
            0.02,
            |x| x >= 0.0,
            "a number >= 0 (sigma of ln r)",
        )?,
        sigma_r_slope: keys.num(
            "perception.sigma_r_slope",
            p.sigma_r_slope,
            0.005,
            |x| x >= 0.0,
            "a number >= 0 (per metre)",
        )?,
        sigma_theta_deg: keys.num(
            "perception.sigma_theta_deg",
            p.sigma_theta_deg,
            1.0,
            |x| x >= 0.0,
            "a number >= 0 (degrees)",
        )?,
        file,
        detector: keys.named(
            "perception.detector",
            p.detector.as_deref(),
            vision::Detector::Orb,
            &[
                vision::Detector::Orb,
                vision::Detector::Sift,
                vision::Detector::Akaze,
            ],
        )?,
        use_attitude: p.use_attitude.unwrap_or(false),
        delay_ms: keys.num(
            "perception.delay_ms",
            p.delay_ms,
            0.0,
            |x| (0.0..=MAX_DELAY_MS).contains(&x),
            &format!(
                "a number in [0, {MAX_DELAY_MS}] (milliseconds between the two frames of an estimate)"
            ),
        )?,
    })
}

/// The largest capture skew a scenario may declare, milliseconds (a minute: far beyond any
/// skew that leaves a guarantee).
const MAX_DELAY_MS: f64 = 60_000.0;

/// The `kind` of a ground textured from a photo; [`vision::Environment`]'s `FromStr` knows
/// only the procedural kinds, since this one needs a file and a resolution.
const IMAGE_KIND: &str = "image";

/// The ground `environment.kind` names, before its resolution is read.
enum Ground {
    Procedural(vision::Environment),
    Image(PathBuf),
}

fn environment(
    keys: &Keys<'_>,
    e: RawEnvironment,
    base_dir: &Path,
) -> Result<EnvironmentSection, ScenarioError> {
    let kind = e
        .kind
        .as_deref()
        .unwrap_or(vision::Environment::Neighborhood.name());
    let ground = if kind == IMAGE_KIND {
        let image = e.image.map(|f| base_dir.join(f));
        Ground::Image(require_file(
            keys,
            "environment.image",
            image.as_deref(),
            "an image path when environment.kind = \"image\"",
            "an existing image file (relative to the scenario file)",
        )?)
    } else {
        Ground::Procedural(kind.parse().map_err(|_| {
            let accepted = vision::Environment::procedural()
                .into_iter()
                .map(|k| k.name().to_string())
                .chain([IMAGE_KIND.to_string()]);
            keys.unknown("environment.kind", kind, accepted)
        })?)
    };
    let fog = keys.num(
        "environment.fog",
        e.fog,
        0.0,
        |x| x >= 0.0,
        "a number >= 0 (per metre; 0..0.05 typical)",
    )?;
    let metres_per_pixel = keys.num(
        "environment.metres_per_pixel",
        e.metres_per_pixel,
        0.1,
        |x| x > 0.0,
        "a number > 0 (metres per pixel)",
    )?;
    let kind = match ground {
        Ground::Procedural(kind) => kind,
        Ground::Image(path) => vision::Environment::Image {
            path,
            metres_per_pixel,
        },
    };
    Ok(EnvironmentSection { kind, fog })
}

fn motion(keys: &Keys<'_>, m: RawMotion) -> Result<PathKind, ScenarioError> {
    keys.named(
        "motion.path",
        m.path.as_deref(),
        PathKind::Straight,
        &[PathKind::Straight, PathKind::LogPolar],
    )
}

fn run(keys: &Keys<'_>, r: RawRun, model: PerceptionModel) -> Result<Run, ScenarioError> {
    let vision = model == PerceptionModel::Vision;
    let default_frames = if vision {
        DEFAULT_FRAMES_EVERY_VISION as i64
    } else {
        0
    };
    let max_rounds = keys.int("run.max_rounds", r.max_rounds, 100_000, 1..=i64::MAX)? as u64;
    let round_timeout_ms = keys.int(
        "run.round_timeout_ms",
        r.round_timeout_ms,
        5_000,
        1..=i64::MAX,
    )? as u64;
    let frames_every = keys.int(
        "run.frames_every",
        r.frames_every,
        default_frames,
        0..=i64::MAX,
    )?;
    let on_unsafe = keys.named(
        "run.on_unsafe",
        r.on_unsafe.as_deref(),
        OnUnsafe::Continue,
        &[OnUnsafe::Continue, OnUnsafe::Stop, OnUnsafe::Hold],
    )?;
    let max_failed_rounds = keys.int(
        "run.max_failed_rounds",
        r.max_failed_rounds,
        DEFAULT_MAX_FAILED_ROUNDS as i64,
        1..=i64::MAX,
    )? as u64;
    let schedule = keys.named(
        "run.schedule",
        r.schedule.as_deref(),
        controller::Schedule::Sequential,
        &controller::Schedule::ALL,
    )?;
    let tick_hz = keys.num(
        "run.tick_hz",
        r.tick_hz,
        super::DEFAULT_TICK_HZ,
        |x| x > 0.0 && x <= 1e6,
        "a number > 0 and at most 1e6 (ticks per second of each follower's clock)",
    )?;
    let max_skew_ms = match r.max_skew_ms {
        None => None,
        Some(v) => Some(keys.num(
            "run.max_skew_ms",
            Some(v),
            0.0,
            |x| x > 0.0 && x <= 60_000.0,
            "a number > 0 and at most 60000 (milliseconds between the two captures of an estimate; under async an estimate whose captures are further apart is discarded)",
        )?),
    };
    if max_skew_ms.is_some() && schedule != controller::Schedule::Async {
        return Err(keys.err(
            "run.max_skew_ms",
            max_skew_ms.unwrap_or_default(),
            "no run.max_skew_ms unless run.schedule = \"async\" (lock-step rounds capture with the drones at rest)",
        ));
    }
    if frames_every > 0 && !vision {
        return Err(keys.err(
            "run.frames_every",
            frames_every,
            "0 (camera frames are recorded only with perception.model = \"vision\")",
        ));
    }
    Ok(Run {
        max_rounds,
        round_timeout_ms,
        frames_every: frames_every as u64,
        on_unsafe,
        max_failed_rounds,
        schedule,
        tick_hz,
        max_skew_ms,
    })
}

#[cfg(test)]
mod tests {
    use swarm_protocol::motion::PathKind;

    use crate::parse_test_scenario as parse;

    #[test]
    fn the_guards_default_to_going_on_and_reject_bad_values_by_key() {
        let s = parse("").expect("valid");
        assert_eq!(s.run.on_unsafe, crate::OnUnsafe::Continue);
        assert_eq!(s.run.max_failed_rounds, 1_000);
        assert_eq!(s.safety.geofence_m, 10.0 * s.safety.d_max);
        assert_eq!(s.run.schedule, controller::Schedule::Sequential);
        let s = parse("[run]\nschedule = \"parallel\"\n").expect("valid");
        assert_eq!(s.run.schedule, controller::Schedule::Parallel);
        assert_eq!(s.run.tick_hz, 2.0);
        let s = parse("[run]\nschedule = \"async\"\ntick_hz = 5\n").expect("valid");
        assert_eq!(
            (s.run.schedule, s.run.tick_hz),
            (controller::Schedule::Async, 5.0)
        );
        let s = parse("[run]\non_unsafe = \"hold\"\n").expect("valid");
        assert_eq!(s.run.on_unsafe, crate::OnUnsafe::Hold);
        for (text, key) in [
            ("[run]\non_unsafe = \"panic\"\n", "run.on_unsafe"),
            (
                "[run]\nschedule = \"asynchronous\"\n",
                "run.schedule = \"asynchronous\": expected one of \"sequential\", \"parallel\", \"async\"",
            ),
            ("[run]\nmax_failed_rounds = 0\n", "run.max_failed_rounds"),
            (
                "[run]\ntick_hz = 0\n",
                "run.tick_hz = 0: expected a number > 0",
            ),
            ("[run]\ntick_hz = -2\n", "run.tick_hz = -2"),
            ("[safety]\ngeofence_m = 15.0\n", "safety.geofence_m"),
        ] {
            let e = parse(text).expect_err(text).to_string();
            assert!(e.contains(key), "{e}");
        }
    }

    #[test]
    fn camera_frames_are_recorded_every_tenth_round_of_vision_runs_only_by_default() {
        assert_eq!(parse("").expect("valid").run.frames_every, 0);
        let v = "[perception]\nmodel = \"vision\"\n";
        assert_eq!(parse(v).expect("valid").run.frames_every, 10);
        let k = parse(&format!("{v}[run]\nframes_every = 3\n")).expect("valid");
        assert_eq!(k.run.frames_every, 3);
        let e = parse("[run]\nframes_every = 5\n").expect_err("not vision");
        assert!(
            e.to_string()
                .contains("run.frames_every = 5: expected 0 (camera frames are recorded only with perception.model = \"vision\")"),
            "{e}"
        );
        let e = parse(&format!("{v}[run]\nframes_every = -1\n")).expect_err("negative");
        assert!(e.to_string().contains("run.frames_every = -1"), "{e}");
    }

    #[test]
    fn the_camera_attitude_defaults_to_level_and_bad_spreads_name_the_key_and_value() {
        let s = parse("").expect("valid");
        assert_eq!(s.swarm.attitude_sigma_deg, 0.0);
        assert!(!s.perception.use_attitude);
        let s = parse("[swarm]\nattitude_sigma_deg = 2\n[perception]\nuse_attitude = true\n")
            .expect("valid");
        assert_eq!(s.swarm.attitude_sigma_deg, 2.0);
        assert!(s.perception.use_attitude);
        for (value, shown) in [("-1.0", "-1"), ("nan", "NaN"), ("inf", "inf"), ("12", "12")] {
            let text = format!("[swarm]\nattitude_sigma_deg = {value}\n");
            let e = parse(&text).expect_err(&text).to_string();
            assert_eq!(
                e,
                format!(
                    "x.toml: key swarm.attitude_sigma_deg = {shown}: expected a number in [0, 10] (degrees: each frame's roll and pitch ~ N(0, σ))"
                )
            );
        }
        let e = parse("[perception]\nuse_attitude = \"yes\"\n").expect_err("not a bool");
        assert!(e.to_string().contains("use_attitude"), "{e}");
    }

    #[test]
    fn the_capture_skew_defaults_to_none_and_bad_values_name_the_key_and_value() {
        assert_eq!(parse("").expect("valid").perception.delay_ms, 0.0);
        let s = parse("[perception]\ndelay_ms = 50\n").expect("valid");
        assert_eq!(s.perception.delay_ms, 50.0);
        for (value, shown) in [
            ("-1.0", "-1"),
            ("nan", "NaN"),
            ("inf", "inf"),
            ("60001", "60001"),
        ] {
            let text = format!("[perception]\ndelay_ms = {value}\n");
            let e = parse(&text).expect_err(&text).to_string();
            assert_eq!(
                e,
                format!(
                    "x.toml: key perception.delay_ms = {shown}: expected a number in [0, 60000] (milliseconds between the two frames of an estimate)"
                )
            );
        }
    }

    #[test]
    fn a_bad_step_radius_names_the_file_the_key_the_value_and_the_expectation() {
        let e = parse("[quantizer]\nstep_radius = 0.9\n").expect_err("invalid");
        assert_eq!(
            e.to_string(),
            "x.toml: key quantizer.step_radius = 0.9: expected a number > 1"
        );
    }

    #[test]
    fn library_kinds_are_read_by_their_own_spelling() {
        let s = parse(
            "[quantizer]\nangle_update = \"paper\"\n[perception]\ndetector = \"akaze\"\n[environment]\nkind = \"karst\"\n[motion]\npath = \"log-polar\"\n",
        )
        .expect("valid");
        assert_eq!(s.angle_update, controller::AngleUpdate::Paper);
        assert_eq!(s.perception.detector, vision::Detector::Akaze);
        assert_eq!(s.environment.kind, vision::Environment::Karst);
        assert_eq!(s.motion, PathKind::LogPolar);
    }

    #[test]
    fn an_unknown_kind_lists_the_accepted_spellings() {
        for (text, message) in [
            (
                "[perception]\ndetector = \"ORB\"\n",
                "x.toml: key perception.detector = \"ORB\": expected one of \"orb\", \"sift\", \"akaze\"",
            ),
            (
                "[environment]\nkind = \"desert\"\n",
                "x.toml: key environment.kind = \"desert\": expected one of \"neighborhood\", \"mountains\", \"karst\", \"image\"",
            ),
            (
                "[motion]\npath = \"logpolar\"\n",
                "x.toml: key motion.path = \"logpolar\": expected one of \"straight\", \"log-polar\"",
            ),
            (
                "[quantizer]\nangle_update = \"short\"\n",
                "x.toml: key quantizer.angle_update = \"short\": expected one of \"paper\", \"shortest-arc\"",
            ),
            (
                "[perception]\nmodel = \"magic\"\n",
                "x.toml: key perception.model = \"magic\": expected one of \"exact\", \"contract\", \"lognormal\", \"empirical\", \"vision\"",
            ),
        ] {
            assert_eq!(parse(text).expect_err(text).to_string(), message);
        }
    }

    #[test]
    fn an_image_ground_needs_an_existing_file_and_carries_its_resolution() {
        let e = parse("[environment]\nkind = \"image\"\n").expect_err("no image");
        assert_eq!(
            e.to_string(),
            "x.toml: key environment.image = (missing): expected an image path when environment.kind = \"image\""
        );
        let dir = tempfile::tempdir().expect("tempdir");
        let photo = dir.path().join("ground.png");
        std::fs::write(&photo, b"not read here").expect("write");
        let s = parse(&format!(
            "[environment]\nkind = \"image\"\nimage = {:?}\nmetres_per_pixel = 0.25\n",
            photo.display().to_string()
        ))
        .expect("valid");
        assert_eq!(
            s.environment.kind,
            vision::Environment::Image {
                path: photo,
                metres_per_pixel: 0.25
            }
        );
    }
}
