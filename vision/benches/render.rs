//! Rendering speed of a 640x480 frame per environment on one core (warm tile cache, fog 0.01,
//! sensor noise on), against the targets (10 ms planar, 50 ms relief) and against a baseline
//! measured in the same run: writing the same buffer with a constant.
//!
//! Each run renders 15 frames at poses moving 0.5 m per frame; a run's figure is the median
//! frame, and the table shows the median over 5 runs of both the wall-clock time and the CPU
//! time of the rendering thread (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`).
//! The machine may be shared: the targets are judged on the CPU time, and the load average
//! is printed before and after.
//!
//! Run: `cargo bench -p vision --bench render [-- NAME...]` (only the environments named).

use std::error::Error;
use std::time::Instant;

use nix::time::{ClockId, clock_gettime};

use vision::{Camera, Environment, Pose, Renderer, Weather};

const FRAMES: usize = 15;
const RUNS: usize = 5;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// CPU time of the calling thread, seconds (`CLOCK_THREAD_CPUTIME_ID`: exact to the
/// nanosecond, unlike `/proc/thread-self/schedstat`, which advances in scheduler ticks).
fn thread_cpu_s() -> Result<f64, Box<dyn Error>> {
    let t = clock_gettime(ClockId::CLOCK_THREAD_CPUTIME_ID)
        .map_err(|e| format!("clock_gettime(CLOCK_THREAD_CPUTIME_ID): {e}"))?;
    Ok(t.tv_sec() as f64 + t.tv_nsec() as f64 * 1e-9)
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|e| format!("unknown ({e})"))
}

/// (wall, CPU) seconds of `f`.
fn timed(f: impl FnOnce() -> Result<(), Box<dyn Error>>) -> Result<(f64, f64), Box<dyn Error>> {
    let (t, c) = (Instant::now(), thread_cpu_s()?);
    f()?;
    let cpu = thread_cpu_s()? - c;
    Ok((t.elapsed().as_secs_f64(), cpu))
}

fn main() -> Result<(), Box<dyn Error>> {
    let camera = Camera::default();
    let mut buf = vec![0u8; camera.rgb_len()];
    let load_before = load_average();
    let baseline = median(
        (0..FRAMES * RUNS)
            .map(|i| {
                let t = Instant::now();
                buf.fill(i as u8);
                std::hint::black_box(&buf);
                t.elapsed().as_secs_f64()
            })
            .collect(),
    );
    let aero = Environment::Image {
        path: "/usr/share/doc/opencv-doc/examples/data/aero1.jpg".into(),
        metres_per_pixel: 0.08,
    };
    println!(
        "render {}x{}, median of {RUNS} runs of {FRAMES} frames; load average before: {load_before}",
        camera.width, camera.height
    );
    println!(
        "{:<13} {:>9} {:>9} {:>8} {:>10} {:>10}",
        "environment", "wall", "CPU", "target", "CPU/target", "CPU/fill"
    );
    let weather = Weather {
        fog: 0.01,
        ..Weather::default()
    };
    let pose = |i: usize| Pose::new(0.5 * i as f64, 0.0, 12.0, 0.3);
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    for (env, target_ms) in [
        (Environment::Neighborhood, 10.0),
        (aero, 10.0),
        (Environment::Mountains, 50.0),
        (Environment::Karst, 50.0),
    ] {
        if !only.is_empty() && !only.iter().any(|n| n == env.name()) {
            continue;
        }
        let renderer = Renderer::new(&env, 7)?;
        // Warm the tile cache over the path.
        for i in 0..FRAMES {
            renderer.render_into(&camera, &pose(i), &weather, &mut buf)?;
        }
        let (mut walls, mut cpus) = (Vec::new(), Vec::new());
        for _ in 0..RUNS {
            let (mut w, mut c) = (Vec::new(), Vec::new());
            for i in 0..FRAMES {
                let (wall, cpu) = timed(|| {
                    renderer.render_into(&camera, &pose(i), &weather, &mut buf)?;
                    Ok(())
                })?;
                w.push(wall);
                c.push(cpu);
            }
            walls.push(median(w));
            cpus.push(median(c));
        }
        let (wall, cpu) = (median(walls), median(cpus));
        println!(
            "{:<13} {:>7.2}ms {:>7.2}ms {:>6.0}ms {:>10.2} {:>9.0}x",
            env.name(),
            1e3 * wall,
            1e3 * cpu,
            target_ms,
            1e3 * cpu / target_ms,
            cpu / baseline
        );
    }
    println!("load average after: {}", load_average());
    Ok(())
}
