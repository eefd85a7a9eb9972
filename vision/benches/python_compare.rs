//! The same ORB + homography pipeline on the same rendered pairs through this crate and through
//! OpenCV's Python bindings (Debian's `python3-opencv`, the same OpenCV build), in one run.
//! Prints per pair the median time of each (5 repeats, single-threaded OpenCV), their ratio
//! (ours / Python; target ≤ 1) and whether the estimates agree (within 1 mm).
//!
//! Run: `cargo bench -p vision --bench python_compare` (needs `/usr/bin/python3` with cv2).

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use vision::{
    Camera, Environment, Headings, Image, ModelChoice, Pipeline, PipelineOptions, Pose, Renderer,
    Weather,
};

const REPEATS: usize = 5;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    opencv::core::set_num_threads(1)?;
    let dir = tempfile::tempdir()?;
    let camera = Camera::default();
    let options = PipelineOptions {
        model: ModelChoice::Homography,
        known_rotation: false,
        ..PipelineOptions::default()
    };
    let offsets = [(3.0, 0.0), (0.0, 4.0), (-5.0, 2.0), (6.0, -6.0), (2.0, 7.0)];
    let mut pairs = Vec::new();
    for (e, env) in [Environment::Neighborhood, Environment::Karst]
        .iter()
        .enumerate()
    {
        let renderer = Renderer::new(env, 42)?;
        for (i, (dx, dy)) in offsets.iter().enumerate() {
            let heading = 0.5 * i as f64;
            let pred = Pose::new(0.0, 0.0, 12.0, heading);
            let cur = Pose::new(*dx, *dy, 12.0, heading);
            let a = renderer.render(&camera, &pred, &Weather::default())?;
            let b = renderer.render(&camera, &cur, &Weather::default())?;
            let (pa, pb) = (
                dir.path().join(format!("{e}-{i}-a.png")),
                dir.path().join(format!("{e}-{i}-b.png")),
            );
            a.save(&pa)?;
            b.save(&pb)?;
            pairs.push((env.name(), pa, pb, heading, *dx, *dy));
        }
    }
    let manifest = serde_json::json!({
        "camera": camera,
        "options": { "max_features": options.max_features, "ratio": options.ratio, "homography_ransac_px": options.homography_ransac_px },
        "repeats": REPEATS,
        "pairs": pairs.iter().map(|(_, a, b, h, _, _)| serde_json::json!({ "pred": a, "cur": b, "altitude": 12.0, "heading_rad": h })).collect::<Vec<_>>(),
    });
    let manifest_path = dir.path().join("manifest.json");
    std::fs::write(&manifest_path, serde_json::to_vec(&manifest)?)?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../benchmarks/vision/compare.py");
    let python = Command::new("/usr/bin/python3")
        .arg(&script)
        .arg(&manifest_path)
        .output()?;
    if !python.status.success() {
        return Err(format!(
            "{} failed: {}",
            script.display(),
            String::from_utf8_lossy(&python.stderr)
        )
        .into());
    }
    let py: serde_json::Value = serde_json::from_slice(&python.stdout)?;
    let mut pipeline = Pipeline::new(&options)?;
    println!(
        "OpenCV (Python) {}, {} repeats per pair, median times, single-threaded",
        py["opencv"], REPEATS
    );
    println!(
        "{:<13} {:>6} {:>6} {:>10} {:>10} {:>7} {:>9} {:>9} {:>6}",
        "env", "dx", "dy", "ours ms", "python ms", "ratio", "ours r", "py r", "agree"
    );
    let mut ratios = Vec::new();
    let mut agree_all = true;
    for (k, (env, pa, pb, heading, dx, dy)) in pairs.iter().enumerate() {
        let (a, b) = (Image::load(pa)?, Image::load(pb)?);
        let mut times = Vec::new();
        let mut est = None;
        for _ in 0..REPEATS {
            let t = Instant::now();
            est = pipeline
                .estimate(a.view(), b.view(), &camera, 12.0, Headings::same(*heading))
                .ok();
            times.push(t.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let ours = times[REPEATS / 2];
        let p = &py["pairs"][k];
        let theirs = p["median_s"].as_f64().unwrap_or(f64::NAN);
        let ratio = ours / theirs;
        ratios.push(ratio);
        let (our_r, py_r, agree) = match (&est, p["dx"].as_f64(), p["dy"].as_f64()) {
            (Some(e), Some(pdx), Some(pdy)) => (
                e.r,
                pdx.hypot(pdy),
                (e.dx - pdx).abs() < 1e-3 && (e.dy - pdy).abs() < 1e-3,
            ),
            (None, None, _) => (f64::NAN, f64::NAN, true),
            (e, pdx, pdy) => (
                e.as_ref().map_or(f64::NAN, |e| e.r),
                pdx.zip(pdy).map_or(f64::NAN, |(x, y)| x.hypot(y)),
                false,
            ),
        };
        agree_all &= agree;
        println!(
            "{env:<13} {dx:>6.1} {dy:>6.1} {:>10.2} {:>10.2} {ratio:>7.3} {our_r:>9.4} {py_r:>9.4} {:>6}",
            1e3 * ours,
            1e3 * theirs,
            if agree { "yes" } else { "NO" }
        );
    }
    ratios.sort_by(f64::total_cmp);
    println!(
        "median ratio ours/python: {:.3} (target <= 1); estimates agree on every pair: {agree_all}",
        ratios[ratios.len() / 2]
    );
    Ok(())
}
