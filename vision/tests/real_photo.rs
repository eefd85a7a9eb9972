//! On a real aerial photograph (OpenCV's `aero1.jpg`, Debian package `opencv-doc`) two crops
//! with a known pixel shift are recovered within 1 px.

use std::path::Path;

use vision::{Camera, Headings, Image, PipelineOptions, estimate_relative};

const AERO1: &str = "/usr/share/doc/opencv-doc/examples/data/aero1.jpg";

#[test]
fn two_crops_of_aero1_with_a_known_shift_are_recovered_within_one_pixel() {
    let photo = Image::load(Path::new(AERO1)).expect("aero1.jpg (install opencv-doc)");
    let (w, h) = (400, 300);
    let camera = Camera::new(w, h, 90.0).expect("camera");
    let altitude = 10.0;
    let f = camera.focal_px();
    for (sx, sy) in [(37_i64, 0_i64), (0, 41), (-53, 22), (80, -60), (12, 9)] {
        let (x0, y0) = (120_i64, 90_i64);
        let a = photo.crop(x0 as u32, y0 as u32, w, h).expect("crop a");
        let b = photo
            .crop((x0 + sx) as u32, (y0 + sy) as u32, w, h)
            .expect("crop b");
        let e = estimate_relative(
            a.view(),
            b.view(),
            &camera,
            altitude,
            Headings::same(0.0),
            &PipelineOptions::default(),
        )
        .expect("estimate");
        // Heading 0: body forward = east = image up, body right = south = image right.
        let right_px = -e.dy * f / altitude;
        let down_px = -e.dx * f / altitude;
        assert!(
            (right_px - sx as f64).abs() < 1.0 && (down_px - sy as f64).abs() < 1.0,
            "shift ({sx}, {sy}) px recovered as ({right_px:.2}, {down_px:.2}) px"
        );
    }
}
