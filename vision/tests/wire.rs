//! Features sent between hosts (`Features::encode` on the predecessor's host, `Features::decode`
//! on the follower's) give the estimate the frames give, bit for bit; hostile packets are typed
//! errors; and the packets of real frames are a small part of the raw frame.
//!
//! Why bit-equality is the right assertion: the estimate is a deterministic function of the two
//! feature sets. Brute-force matching is exhaustive; OpenCV's RANSAC (homography, five-point
//! essential) seeds its generator afresh on every call, so the same matches give the same model
//! (`feature_cache.rs` already shows `estimate` and `features` + `estimate_with` agree bit for
//! bit). So if the decoded features are the features that were encoded (same points, same
//! descriptor bytes, same matrix type and shape, same detector and frame size), every float of
//! the estimate and every diagnostic must be identical; a difference means the packet lost or
//! changed something, and is a failure, not noise.
//!
//! FLANN is the exception: OpenCV's FLANN index (LSH for ORB, KD-trees for SIFT) draws from a
//! process-wide generator, so two estimates from the *same two frames* differ (by about 2 mm at
//! 5 m, measured while writing this test). For FLANN the test asserts agreement within 1 cm,
//! which is what the frames themselves give.

use std::sync::OnceLock;

use proptest::prelude::*;
use vision::pipeline::Features;
use vision::pipeline::wire::HEADER_BYTES;
use vision::{
    Attitude, Attitudes, Camera, DecodeError, Detector, Environment, EstimateError, Frame,
    Headings, Matcher, Pipeline, PipelineOptions, Pose, RelativeEstimate, Renderer, Weather,
};

const ALTITUDE: f64 = 12.0;

/// The same outcome, bit for bit: every float compared by its bits, the diagnostics (inlier
/// pixels included) by equality, errors by their message.
fn assert_identical(
    frames: &Result<RelativeEstimate, EstimateError>,
    sent: &Result<RelativeEstimate, EstimateError>,
    what: &str,
) {
    match (frames, sent) {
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
            let counts = |e: &RelativeEstimate| {
                let d = &e.diagnostics;
                (
                    d.keypoints_pred,
                    d.keypoints_cur,
                    d.matches,
                    d.inliers,
                    d.model,
                )
            };
            assert_eq!(
                counts(a),
                counts(b),
                "{what}: (keypoints pred, keypoints cur, matches, inliers, model)"
            );
            assert!(
                a.diagnostics == b.diagnostics,
                "{what}: diagnostics differ (matrix, score ratio or inlier pixels)"
            );
        }
        (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "{what}: errors"),
        (a, b) => panic!(
            "{what}: from the frames {:?} but from the sent features {:?}",
            a.as_ref().map(|e| (e.dx, e.dy)),
            b.as_ref().map(|e| (e.dx, e.dy))
        ),
    }
}

/// One pair of a test: the two poses and attitudes.
struct Case {
    pred: Pose,
    cur: Pose,
    attitudes: Attitudes,
}

fn cases() -> Vec<Case> {
    let level = Attitudes::LEVEL;
    let deg = f64::to_radians;
    vec![
        Case {
            pred: Pose::new(0.0, 0.0, ALTITUDE, 0.0),
            cur: Pose::new(4.0, 3.0, ALTITUDE, 0.0),
            attitudes: level,
        },
        Case {
            pred: Pose::new(-2.0, 5.0, ALTITUDE, deg(30.0)),
            cur: Pose::new(-8.0, 1.0, ALTITUDE, deg(40.0)),
            attitudes: level,
        },
        // Tilted cameras, de-rotated by the attitudes (as the agents do with `use_attitude`).
        Case {
            pred: Pose::new(3.0, -4.0, ALTITUDE, 0.0),
            cur: Pose::new(6.0, 2.0, ALTITUDE, 0.0),
            attitudes: Attitudes {
                pred: Attitude::from_degrees(0.0, 5.0),
                cur: Attitude::from_degrees(-4.0, 2.0),
            },
        },
        // Too far apart in karst and mountains: the failure must be the same too.
        Case {
            pred: Pose::new(0.0, 0.0, ALTITUDE, 0.0),
            cur: Pose::new(15.0, 13.0, ALTITUDE, 0.0),
            attitudes: level,
        },
    ]
}

/// For every case, the estimate an agent makes from the two frames (`estimate_tilted`, one
/// pipeline) against the estimate from the predecessor's features encoded by another pipeline
/// (the predecessor's host), decoded, and matched with the follower's own features. Returns
/// how many estimates succeeded. With FLANN, only the first three cases, compared within 1 cm.
fn compare(env: &Environment, detector: Detector, matcher: Matcher) -> usize {
    let renderer = Renderer::new(env, 7).expect("renderer");
    let camera = Camera::default();
    let weather = Weather::default();
    let mut ok = 0;
    let exact = matcher == Matcher::BruteForce;
    let all = cases();
    for (i, case) in all
        .iter()
        .enumerate()
        .take(if exact { all.len() } else { 3 })
    {
        let tilted = case.attitudes != Attitudes::LEVEL;
        let options = PipelineOptions {
            detector,
            matcher,
            use_attitude: tilted,
            ..PipelineOptions::default()
        };
        let pred = renderer
            .render_tilted(&camera, &case.pred, &case.attitudes.pred, &weather)
            .expect("render pred");
        let cur = renderer
            .render_tilted(&camera, &case.cur, &case.attitudes.cur, &weather)
            .expect("render cur");
        let altitude = renderer.altitude_above_ground(&camera, &case.pred);
        let headings = Headings {
            pred_rad: case.pred.heading_rad,
            cur_rad: case.cur.heading_rad,
        };
        let what = format!("{env} {detector} {matcher:?} case {i}");

        // One host: the follower has both frames.
        let from_frames = Pipeline::new(&options).expect("pipeline").estimate_tilted(
            pred.view(),
            cur.view(),
            &camera,
            altitude,
            headings,
            case.attitudes,
        );
        // Two hosts: the predecessor's host detects and encodes ...
        let packet = Pipeline::new(&options)
            .expect("sender pipeline")
            .features(pred.view())
            .expect("sender features")
            .encode();
        // ... and the follower's decodes and matches with its own frame's features.
        let received = Features::decode(&packet).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(!received.has_pixels());
        assert!(
            received.encode() == packet,
            "{what}: the decoded features encode to other bytes"
        );
        let mut follower = Pipeline::new(&options).expect("follower pipeline");
        let own = follower.features(cur.view()).expect("own features");
        let from_sent = follower.estimate_with_attitudes(
            &received,
            &own,
            &camera,
            altitude,
            headings,
            case.attitudes,
        );
        if exact {
            assert_identical(&from_frames, &from_sent, &what);
        } else {
            let (a, b) = (
                from_frames.as_ref().expect("FLANN on frames"),
                from_sent.as_ref().expect("FLANN on sent features"),
            );
            assert!(
                (a.dx - b.dx).abs() < 0.01 && (a.dy - b.dy).abs() < 0.01,
                "{what}: ({}, {}) vs ({}, {})",
                a.dx,
                a.dy,
                b.dx,
                b.dy
            );
        }
        if let Ok(e) = &from_frames {
            ok += 1;
            let truth = (case.cur.x - case.pred.x).hypot(case.cur.y - case.pred.y);
            assert!(
                (e.r - truth).abs() < 0.1 * truth,
                "{what}: r {} of {truth}",
                e.r
            );
        }
    }
    ok
}

#[test]
fn orb_estimates_from_sent_descriptors_equal_those_from_the_frames() {
    for env in [
        Environment::Neighborhood,
        Environment::Mountains,
        Environment::Karst,
    ] {
        let ok = compare(&env, Detector::Orb, Matcher::BruteForce);
        assert!(ok >= 3, "{env}: only {ok} estimates to compare");
    }
}

#[test]
fn sift_and_akaze_estimates_from_sent_descriptors_equal_those_from_the_frames() {
    for env in [
        Environment::Neighborhood,
        Environment::Mountains,
        Environment::Karst,
    ] {
        for detector in [Detector::Sift, Detector::Akaze] {
            let ok = compare(&env, detector, Matcher::BruteForce);
            assert!(ok >= 2, "{env} {detector}: only {ok} estimates to compare");
        }
    }
}

/// FLANN too (LSH for ORB, KD-trees for SIFT), within 1 cm: its index is not deterministic
/// (see the file's docs).
#[test]
fn flann_estimates_from_sent_descriptors_equal_those_from_the_frames() {
    for detector in [Detector::Orb, Detector::Sift] {
        let ok = compare(&Environment::Neighborhood, detector, Matcher::Flann);
        assert!(ok >= 2, "{detector}: only {ok} estimates to compare");
    }
}

/// The comparison sees a change of half a pixel in one keypoint: moving one inlier of the
/// predecessor in the packet changes the estimate's diagnostics (so bit-equality above is not
/// vacuous), and dropping the last keypoint changes the keypoint count.
#[test]
fn a_packet_with_one_inlier_moved_or_one_keypoint_dropped_gives_another_estimate() {
    let renderer = Renderer::new(&Environment::Neighborhood, 7).expect("renderer");
    let camera = Camera::default();
    let (pred, cur) = (
        Pose::new(0.0, 0.0, ALTITUDE, 0.0),
        Pose::new(4.0, 3.0, ALTITUDE, 0.0),
    );
    let w = Weather::default();
    let pred = renderer.render(&camera, &pred, &w).expect("render");
    let cur = renderer.render(&camera, &cur, &w).expect("render");
    let mut p = Pipeline::new(&PipelineOptions::default()).expect("pipeline");
    let packet = p.features(pred.view()).expect("features").encode();
    let own = p.features(cur.view()).expect("features");
    let mut estimate = |bytes: &[u8]| {
        let f = Features::decode(bytes).expect("decode");
        p.estimate_with(&f, &own, &camera, ALTITUDE, Headings::same(0.0))
            .expect("estimate")
    };
    let exact = estimate(&packet);
    let n = u32::from_le_bytes(packet[16..20].try_into().expect("4 bytes")) as usize;
    let point = |b: &[u8], i: usize| {
        let at = HEADER_BYTES + 8 * i;
        (
            f32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes")),
            f32::from_le_bytes(b[at + 4..at + 8].try_into().expect("4 bytes")),
        )
    };
    let [u, v, ..] = exact.diagnostics.inlier_pairs[0];
    let i = (0..n)
        .find(|&i| point(&packet, i) == (u, v))
        .expect("the inlier is a keypoint of the packet");
    let mut moved = packet.clone();
    let at = HEADER_BYTES + 8 * i;
    moved[at..at + 4].copy_from_slice(&(u + 0.5).to_le_bytes());
    let changed = estimate(&moved);
    assert_ne!(
        exact.diagnostics, changed.diagnostics,
        "keypoint {i} moved by 0.5 px"
    );

    // Drop the last keypoint and its descriptor (both counts one less: still a valid packet).
    let mut dropped = packet[..HEADER_BYTES + 8 * (n - 1)].to_vec();
    let descriptors = HEADER_BYTES + 8 * n;
    dropped.extend_from_slice(&packet[descriptors..descriptors + 32 * (n - 1)]);
    let less = ((n - 1) as u32).to_le_bytes();
    dropped[16..20].copy_from_slice(&less);
    dropped[20..24].copy_from_slice(&less);
    let fewer = estimate(&dropped);
    assert_eq!(fewer.diagnostics.keypoints_pred, n - 1);
    assert_ne!(exact.diagnostics, fewer.diagnostics);
}

#[test]
fn sub_pixel_refinement_of_decoded_features_is_an_error_naming_the_frame() {
    let renderer = Renderer::new(&Environment::Neighborhood, 7).expect("renderer");
    let camera = Camera::default();
    let w = Weather::default();
    let pred = renderer
        .render(&camera, &Pose::new(0.0, 0.0, ALTITUDE, 0.0), &w)
        .expect("render");
    let cur = renderer
        .render(&camera, &Pose::new(3.0, 0.0, ALTITUDE, 0.0), &w)
        .expect("render");
    let options = PipelineOptions {
        subpixel: true,
        ..PipelineOptions::default()
    };
    let mut p = Pipeline::new(&options).expect("pipeline");
    let fa = p.features(pred.view()).expect("features");
    let fb = p.features(cur.view()).expect("features");
    let sent = Features::decode(&fa.encode()).expect("decode");
    let refined = p
        .estimate_with(&fa, &fb, &camera, ALTITUDE, Headings::same(0.0))
        .expect("with pixels, sub-pixel refinement works");
    assert!((refined.r - 3.0).abs() < 0.1, "{}", refined.r);
    let e = p
        .estimate_with(&sent, &fb, &camera, ALTITUDE, Headings::same(0.0))
        .expect_err("no pixels to refine in");
    assert!(
        matches!(e, EstimateError::NoPixels { frame: Frame::Pred }),
        "{e}"
    );
    assert!(e.to_string().contains("subpixel"), "{e}");
}

/// A real packet (ORB, neighborhood), made once for the property tests.
fn real_packet() -> &'static [u8] {
    static PACKET: OnceLock<Vec<u8>> = OnceLock::new();
    PACKET.get_or_init(|| {
        let renderer = Renderer::new(&Environment::Neighborhood, 7).expect("renderer");
        let frame = renderer
            .render(
                &Camera::default(),
                &Pose::new(1.0, 2.0, ALTITUDE, 0.0),
                &Weather::default(),
            )
            .expect("render");
        let mut p = Pipeline::new(&PipelineOptions {
            max_features: 300,
            ..PipelineOptions::default()
        })
        .expect("pipeline");
        p.features(frame.view()).expect("features").encode()
    })
}

#[test]
fn header_fields_that_are_wrong_are_named() {
    let good = real_packet();
    let with = |at: usize, bytes: &[u8]| {
        let mut b = good.to_vec();
        b[at..at + bytes.len()].copy_from_slice(bytes);
        Features::decode(&b).expect_err("bad packet")
    };
    let e = with(0, b"JPEG");
    assert!(matches!(e, DecodeError::BadMagic { .. }), "{e}");
    let e = with(4, &2u16.to_le_bytes());
    assert!(
        matches!(e, DecodeError::UnsupportedVersion { found: 2 }),
        "{e}"
    );
    let e = with(6, &[9]);
    assert!(matches!(e, DecodeError::UnknownDetector { code: 9 }), "{e}");
    assert!(e.to_string().contains("byte 6"), "{e}");
    let e = with(7, &[3]);
    assert!(matches!(e, DecodeError::UnknownElement { code: 3 }), "{e}");
    // SIFT named over ORB's byte descriptors.
    let e = with(6, &[1]);
    assert!(
        matches!(
            e,
            DecodeError::DescriptorShape {
                detector: Detector::Sift,
                cols: 32,
                expected_cols: 128,
                ..
            }
        ),
        "{e}"
    );
    let e = with(24, &33u32.to_le_bytes());
    assert!(
        matches!(
            e,
            DecodeError::DescriptorShape {
                cols: 33,
                expected_cols: 32,
                ..
            }
        ),
        "{e}"
    );
    let e = with(8, &0u32.to_le_bytes());
    assert!(matches!(e, DecodeError::FrameSize { width: 0, .. }), "{e}");
    let e = with(20, &7u32.to_le_bytes());
    assert!(
        matches!(
            e,
            DecodeError::CountsDisagree {
                descriptor_rows: 7,
                ..
            }
        ),
        "{e}"
    );
    // A count beyond the packet is a truncation, found before anything is allocated.
    let e = with(16, &[0xff; 8]);
    assert!(
        matches!(
            e,
            DecodeError::Truncated {
                what: "keypoints",
                offset: HEADER_BYTES,
                ..
            }
        ),
        "{e}"
    );
    let e = with(HEADER_BYTES, &f32::NAN.to_le_bytes());
    assert!(
        matches!(e, DecodeError::KeypointOutside { index: 0, .. }),
        "{e}"
    );
    let e = with(HEADER_BYTES + 4, &481f32.to_le_bytes());
    assert!(
        matches!(e, DecodeError::KeypointOutside { index: 0, .. }),
        "{e}"
    );
    let mut long = good.to_vec();
    long.push(0);
    let e = Features::decode(&long).expect_err("trailing byte");
    assert!(
        matches!(e, DecodeError::TrailingBytes { expected, len } if expected + 1 == len),
        "{e}"
    );
}

/// Every proper prefix of a packet, all of them, is a truncation reported at the end of the
/// prefix, inside the field it cuts.
#[test]
fn every_prefix_of_a_packet_is_reported_truncated() {
    let good = real_packet();
    assert!(Features::decode(good).is_ok());
    for k in 0..good.len() {
        match Features::decode(&good[..k]) {
            Err(DecodeError::Truncated {
                len,
                offset,
                needed,
                ..
            }) => {
                assert_eq!(len, k);
                assert!(offset <= k && offset + needed > k, "prefix of {k} bytes");
            }
            other => panic!("prefix of {k} of {} bytes: {other:?}", good.len()),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Garbled packets never panic; when one still decodes, it is a packet in its own right:
    /// encoding and decoding it again gives the same bytes and keypoint count.
    #[test]
    fn garbled_packets_decode_or_fail_without_panicking(
        flips in proptest::collection::vec((0usize..1_000_000, any::<u8>()), 1..6),
        cut in proptest::option::of(0usize..1_000_000),
    ) {
        let mut b = real_packet().to_vec();
        for (at, x) in flips {
            let i = at % b.len();
            b[i] ^= x.max(1);
        }
        if let Some(c) = cut {
            b.truncate(c % (b.len() + 1));
        }
        if let Ok(f) = Features::decode(&b) {
            let again = f.encode();
            let g = Features::decode(&again).expect("a decoded packet re-encodes validly");
            prop_assert_eq!(g.len(), f.len());
            prop_assert_eq!(g.encode(), again);
            prop_assert_eq!((g.width(), g.height(), g.detector()), (f.width(), f.height(), f.detector()));
        }
    }

    /// Random bytes are not features (the magic alone makes that almost sure; a packet that
    /// starts right is still checked field by field).
    #[test]
    fn random_bytes_are_errors(mut b in proptest::collection::vec(any::<u8>(), 0..200), magic in any::<bool>()) {
        if magic && b.len() >= 6 {
            b[..4].copy_from_slice(b"SWFD");
            b[4..6].copy_from_slice(&1u16.to_le_bytes());
        }
        if let Ok(f) = Features::decode(&b) {
            let g = Features::decode(&f.encode()).expect("a decoded packet re-encodes validly");
            prop_assert_eq!((g.len(), g.width(), g.height()), (f.len(), f.width(), f.height()));
        }
    }
}

/// Bytes a cross-host round sends per estimate: the predecessor's packet against its raw RGB
/// frame, for real frames of every environment and detector. Printed as a table (run with
/// `--nocapture`); asserted: the layout's size, and that ORB and AKAZE packets are well under the
/// frame.
#[test]
fn packets_of_real_frames_are_a_fraction_of_the_raw_frame() {
    let camera = Camera::default();
    let raw = camera.rgb_len();
    assert_eq!(raw, 640 * 480 * 3);
    println!("| environment | detector | keypoints | packet bytes | of the raw {raw}-byte frame |");
    println!("|---|---|---|---|---|");
    for env in [
        Environment::Neighborhood,
        Environment::Mountains,
        Environment::Karst,
    ] {
        let renderer = Renderer::new(&env, 7).expect("renderer");
        let frame = renderer
            .render(
                &camera,
                &Pose::new(2.0, 1.0, ALTITUDE, 0.0),
                &Weather::default(),
            )
            .expect("render");
        for (detector, per_keypoint) in [
            (Detector::Orb, 8 + 32),
            (Detector::Akaze, 8 + 61),
            (Detector::Sift, 8 + 128),
        ] {
            let f = Pipeline::new(&PipelineOptions::with_detector(detector))
                .expect("pipeline")
                .features(frame.view())
                .expect("features");
            let bytes = f.encode().len();
            assert_eq!(
                bytes,
                HEADER_BYTES + per_keypoint * f.len(),
                "{env} {detector}"
            );
            println!(
                "| {env} | {detector} | {} | {bytes} | {:.1} % |",
                f.len(),
                100.0 * bytes as f64 / raw as f64
            );
            if detector != Detector::Sift {
                assert!(bytes * 5 < raw, "{env} {detector}: {bytes} bytes");
            }
        }
    }
}
