//! Rendering speed of a 640x480 frame per environment on one core (warm tile cache), median of
//! 15 frames at poses moving 0.5 m per frame, against the targets (10 ms planar, 50 ms relief)
//! and against a baseline measured in the same run: writing the same buffer with a constant.
//!
//! Run: `cargo bench -p vision --bench render`.

use std::time::Instant;

use vision::{Camera, Environment, Pose, Renderer, Weather};

const FRAMES: usize = 15;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let camera = Camera::default();
    let mut buf = vec![0u8; camera.rgb_len()];
    let baseline = median(
        (0..FRAMES)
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
        "{:<13} {:>8} {:>10} {:>9} {:>14}",
        "environment", "median", "target", "vs target", "vs fill baseline"
    );
    for (env, target_ms) in [
        (Environment::Neighborhood, 10.0),
        (aero, 10.0),
        (Environment::Mountains, 50.0),
        (Environment::Karst, 50.0),
    ] {
        let renderer = Renderer::new(&env, 7)?;
        let weather = Weather {
            fog: 0.01,
            ..Weather::default()
        };
        // Warm the tile cache over the path.
        for i in 0..FRAMES {
            renderer.render_into(
                &camera,
                &Pose::new(0.5 * i as f64, 0.0, 12.0, 0.3),
                &weather,
                &mut buf,
            )?;
        }
        let times: Vec<f64> = (0..FRAMES)
            .map(|i| {
                let t = Instant::now();
                let r = renderer.render_into(
                    &camera,
                    &Pose::new(0.5 * i as f64, 0.0, 12.0, 0.3),
                    &weather,
                    &mut buf,
                );
                let dt = t.elapsed().as_secs_f64();
                r.map(|()| dt)
            })
            .collect::<Result<_, _>>()?;
        let m = median(times);
        println!(
            "{:<13} {:>6.2}ms {:>8.0}ms {:>9.2} {:>14.0}x",
            env.name(),
            1e3 * m,
            target_ms,
            1e3 * m / target_ms,
            m / baseline
        );
    }
    Ok(())
}
