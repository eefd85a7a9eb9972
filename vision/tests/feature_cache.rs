//! Features detected once and reused (`Pipeline::features` + `Pipeline::estimate_with`) give
//! exactly what `Pipeline::estimate` gives, bit for bit, for estimates and for failures.

use vision::pipeline::Features;
use vision::{
    Camera, Detector, Environment, EstimateError, Frame, Headings, Image, ModelChoice, Pipeline,
    PipelineOptions, Pose, RelativeEstimate, Renderer, Weather,
};

const ALTITUDE: f64 = 12.0;

fn render(renderer: &Renderer, pose: &Pose, weather: &Weather) -> Image {
    renderer
        .render(&Camera::default(), pose, weather)
        .expect("render")
}

/// The same outcome, bit for bit: every float compared by its bits, errors by their message.
fn assert_identical(
    uncached: &Result<RelativeEstimate, EstimateError>,
    cached: &Result<RelativeEstimate, EstimateError>,
    what: &str,
) {
    match (uncached, cached) {
        (Ok(a), Ok(b)) => {
            for (name, x, y) in [
                ("dx", a.dx, b.dx),
                ("dy", a.dy, b.dy),
                ("r", a.r, b.r),
                ("theta", a.theta, b.theta),
                ("dz", a.diagnostics.dz, b.diagnostics.dz),
                (
                    "rotation",
                    a.diagnostics.rotation_rad,
                    b.diagnostics.rotation_rad,
                ),
            ] {
                assert_eq!(x.to_bits(), y.to_bits(), "{what}: {name} {x} vs {y}");
            }
            assert_eq!(a.diagnostics, b.diagnostics, "{what}: diagnostics");
        }
        (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "{what}: errors"),
        (a, b) => panic!("{what}: uncached {a:?} but cached {b:?}"),
    }
}

/// Predecessor at the origin, the follower at several distances and bearings (near ones that
/// succeed, far ones that fail); one predecessor feature set for all of them.
fn compare_group(env: &Environment, fog: f64, options: &PipelineOptions) -> (usize, usize) {
    let renderer = Renderer::new(env, 7).expect("renderer");
    let camera = Camera::default();
    let weather = Weather::with_fog(fog);
    let pred_pose = Pose::new(0.0, 0.0, ALTITUDE, 0.0);
    let pred = render(&renderer, &pred_pose, &weather);
    let altitude = renderer.altitude_above_ground(&camera, &pred_pose);
    let mut cached_pipeline = Pipeline::new(options).expect("pipeline");
    let pred_features = cached_pipeline.features(pred.view()).expect("features");
    let (mut ok, mut failed) = (0, 0);
    for (r, deg) in [
        (3.0, 10.0),
        (6.0, 30.0),
        (9.0, 135.0),
        (13.0, 250.0),
        (19.5, 300.0),
    ] {
        let t = f64::to_radians(deg);
        let cur = render(
            &renderer,
            &Pose::new(r * t.cos(), r * t.sin(), ALTITUDE, 0.0),
            &weather,
        );
        // A fresh pipeline for the uncached path, so no state can be shared with the cached one.
        let uncached = Pipeline::new(options).expect("pipeline").estimate(
            pred.view(),
            cur.view(),
            &camera,
            altitude,
            Headings::same(0.0),
        );
        let cur_features = cached_pipeline.features(cur.view()).expect("features");
        let cached = cached_pipeline.estimate_with(
            &pred_features,
            &cur_features,
            &camera,
            altitude,
            Headings::same(0.0),
        );
        assert_identical(
            &uncached,
            &cached,
            &format!("{env} fog {fog} r {r} at {deg}°"),
        );
        if uncached.is_ok() {
            ok += 1
        } else {
            failed += 1
        }
    }
    (ok, failed)
}

#[test]
fn cached_features_give_bit_identical_estimates_for_every_model() {
    for model in [
        ModelChoice::Auto,
        ModelChoice::Homography,
        ModelChoice::Essential,
    ] {
        let options = PipelineOptions {
            model,
            ..PipelineOptions::default()
        };
        let (ok, _) = compare_group(&Environment::Neighborhood, 0.0, &options);
        assert!(
            ok >= 3,
            "{model:?}: only {ok} estimates, the comparison needs some"
        );
    }
}

#[test]
fn cached_features_give_the_same_failures_in_fog_and_in_other_environments() {
    let options = PipelineOptions::default();
    let mut failures = 0;
    for (env, fog) in [
        (Environment::Mountains, 0.0),
        (Environment::Karst, 0.0125),
        (Environment::Mountains, 0.05),
    ] {
        failures += compare_group(&env, fog, &options).1;
    }
    assert!(
        failures >= 1,
        "the comparison should include failed estimates"
    );
}

#[test]
fn features_are_shared_across_threads_and_pipelines() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<Features>();
    let renderer = Renderer::new(&Environment::Neighborhood, 3).expect("renderer");
    let camera = Camera::default();
    let pred = render(
        &renderer,
        &Pose::new(0.0, 0.0, ALTITUDE, 0.0),
        &Weather::default(),
    );
    let options = PipelineOptions::default();
    let pred_features = Pipeline::new(&options)
        .expect("pipeline")
        .features(pred.view())
        .expect("features");
    assert!(pred_features.len() > 100, "{pred_features:?}");
    assert_eq!(
        (pred_features.width(), pred_features.height()),
        (camera.width, camera.height)
    );
    let results: Vec<f64> = std::thread::scope(|s| {
        let handles: Vec<_> = [4.0, 7.0]
            .into_iter()
            .map(|x| {
                let (pred_features, renderer, options) = (&pred_features, &renderer, &options);
                s.spawn(move || {
                    let cur = render(
                        renderer,
                        &Pose::new(x, 0.0, ALTITUDE, 0.0),
                        &Weather::default(),
                    );
                    let mut p = Pipeline::new(options).expect("pipeline");
                    let fc = p.features(cur.view()).expect("features");
                    p.estimate_with(pred_features, &fc, &camera, ALTITUDE, Headings::same(0.0))
                        .expect("estimate")
                        .r
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("thread"))
            .collect()
    });
    assert!((results[0] - 4.0).abs() < 0.3, "{results:?}");
    assert!((results[1] - 7.0).abs() < 0.5, "{results:?}");
}

#[test]
fn features_of_another_detector_or_size_are_errors_naming_the_frame() {
    let renderer = Renderer::new(&Environment::Neighborhood, 3).expect("renderer");
    let camera = Camera::default();
    let frame = render(
        &renderer,
        &Pose::new(0.0, 0.0, ALTITUDE, 0.0),
        &Weather::default(),
    );
    let mut orb = Pipeline::new(&PipelineOptions::default()).expect("orb");
    let mut akaze = Pipeline::new(&PipelineOptions::with_detector(Detector::Akaze)).expect("akaze");
    let fo = orb.features(frame.view()).expect("orb features");
    let fa = akaze.features(frame.view()).expect("akaze features");
    assert_eq!(fa.detector(), Detector::Akaze);
    let e = orb
        .estimate_with(&fo, &fa, &camera, ALTITUDE, Headings::same(0.0))
        .expect_err("mixed detectors");
    assert!(
        matches!(
            e,
            EstimateError::FeaturesMismatch {
                frame: Frame::Cur,
                features: Detector::Akaze,
                pipeline: Detector::Orb
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("akaze"), "{e}");

    let small = Camera::new(320, 240, camera.hfov_deg).expect("camera");
    let e = orb
        .estimate_with(&fo, &fo, &small, ALTITUDE, Headings::same(0.0))
        .expect_err("size");
    assert!(
        matches!(
            e,
            EstimateError::FrameSize {
                frame: Frame::Pred,
                expected_width: 320,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn a_featureless_predecessor_is_reported_as_such_by_both_paths() {
    let camera = Camera::default();
    let blank = Image::new(camera.width, camera.height);
    let mut p = Pipeline::new(&PipelineOptions::default()).expect("pipeline");
    let f = p.features(blank.view()).expect("features of a blank frame");
    assert!(f.is_empty(), "{f:?}");
    let e = p
        .estimate_with(&f, &f, &camera, ALTITUDE, Headings::same(0.0))
        .expect_err("no features");
    assert!(
        matches!(
            e,
            EstimateError::TooFewFeatures {
                frame: Frame::Pred,
                found: 0,
                ..
            }
        ),
        "{e}"
    );
    let u = p
        .estimate(
            blank.view(),
            blank.view(),
            &camera,
            ALTITUDE,
            Headings::same(0.0),
        )
        .expect_err("no features");
    assert_eq!(u.to_string(), e.to_string());
}
