//! The wire encoding of [`Features`]: what a predecessor on another host sends instead of its
//! frame (the paper's drones "exchange image feature descriptors"). A child of the pipeline
//! module: it reads and builds the private fields of `Features`, and uses [`super::options`]
//! (the detector) and nothing else of the pipeline.
//!
//! Everything [`super::Pipeline::estimate_with`] reads from a frame's features travels: the
//! keypoint positions (the only part of OpenCV's `KeyPoint` the matcher and the geometry use),
//! the descriptor matrix, the frame's width and height and the detector. The grey levels do not
//! (they are the frame, 307,200 bytes at 640×480): decoded features cannot be refined to
//! sub-pixel accuracy ([`super::EstimateError::NoPixels`]). The altimeter reading and the
//! camera attitude are not part of `Features` either; they travel in the frame header as on one
//! host.
//!
//! Layout, version 1, little-endian, no padding (28 bytes of header):
//!
//! | bytes | field |
//! |---|---|
//! | 0..4 | magic `SWFD` |
//! | 4..6 | version, `u16` (1) |
//! | 6 | detector: 0 ORB, 1 SIFT, 2 AKAZE |
//! | 7 | descriptor element: 0 `u8`, 1 `f32`, 2 `f32` holding integers 0..=255, sent as one byte each |
//! | 8..12 | frame width, `u32` (pixels) |
//! | 12..16 | frame height, `u32` |
//! | 16..20 | keypoints `n`, `u32` |
//! | 20..24 | descriptor rows, `u32` (must equal `n`) |
//! | 24..28 | descriptor length, elements per row, `u32` (ORB 32, AKAZE 61, SIFT 128) |
//! | 28.. | `n` keypoints, `(x, y)` as two `f32` (pixels) |
//! | then | `n` descriptor rows, row-major, in the element encoding of byte 7 |
//!
//! OpenCV's SIFT stores integers 0..=255 in its float descriptors, so SIFT features are sent as
//! one byte per element (code 2) and decode to the same floats, bit for bit; a descriptor with
//! any other value is sent as raw `f32` (code 1). A packet decodes to exactly the features that
//! were encoded, so an estimate from decoded features equals the one from the frames, bit for
//! bit (`vision/tests/wire.rs`).

use opencv::core::{self, Mat, Point2f};
use opencv::prelude::*;

use super::Features;
use super::options::Detector;

/// The first four bytes of every packet.
pub const MAGIC: [u8; 4] = *b"SWFD";
/// The version [`Features::encode`] writes and [`Features::decode`] reads.
pub const VERSION: u16 = 1;
/// Bytes before the keypoints.
pub const HEADER_BYTES: usize = 28;
/// Largest frame side accepted, pixels.
const MAX_SIDE: u32 = 1 << 15;

/// How descriptor elements are sent (byte 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Element {
    /// Binary descriptors (ORB, AKAZE): bytes, sent as they are.
    U8 = 0,
    /// Float descriptors, sent as little-endian `f32`.
    F32 = 1,
    /// Float descriptors whose every element is an integer in 0..=255, one byte each.
    F32AsU8 = 2,
}

impl Element {
    fn from_code(code: u8) -> Option<Element> {
        match code {
            0 => Some(Element::U8),
            1 => Some(Element::F32),
            2 => Some(Element::F32AsU8),
            _ => None,
        }
    }

    /// Bytes per element on the wire.
    fn wire_bytes(self) -> usize {
        match self {
            Element::U8 | Element::F32AsU8 => 1,
            Element::F32 => 4,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Element::U8 => "u8",
            Element::F32 => "f32",
            Element::F32AsU8 => "f32 sent as u8",
        }
    }
}

fn detector_code(d: Detector) -> u8 {
    match d {
        Detector::Orb => 0,
        Detector::Sift => 1,
        Detector::Akaze => 2,
    }
}

fn detector_from_code(code: u8) -> Option<Detector> {
    match code {
        0 => Some(Detector::Orb),
        1 => Some(Detector::Sift),
        2 => Some(Detector::Akaze),
        _ => None,
    }
}

/// The descriptor a detector (as the pipeline configures it) gives: whether its elements are
/// floats, and how many per keypoint.
pub(super) fn descriptor_shape(d: Detector) -> (bool, usize) {
    match d {
        Detector::Orb => (false, 32),
        // MLDB, full size: 486 bits.
        Detector::Akaze => (false, 61),
        Detector::Sift => (true, 128),
    }
}

/// Why a packet is not the encoding of a frame's features. Each names the field and the byte.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The packet ends before a field does.
    #[error(
        "feature packet truncated at byte {len}: the {what} at byte {offset} need {needed} bytes"
    )]
    Truncated {
        /// The field cut short (`magic`, `header`, `keypoints`, `descriptors`).
        what: &'static str,
        /// Where the field starts.
        offset: usize,
        /// Bytes the field takes.
        needed: usize,
        /// Bytes in the packet.
        len: usize,
    },
    /// The first four bytes are not [`MAGIC`].
    #[error("not a feature packet: bytes 0..4 are {found:02x?}, expected {MAGIC:02x?} (\"SWFD\")")]
    BadMagic {
        /// The first four bytes.
        found: [u8; 4],
    },
    /// A version this build does not read.
    #[error("feature packet version {found} (bytes 4..6): this build reads version {VERSION}")]
    UnsupportedVersion {
        /// The version in the packet.
        found: u16,
    },
    /// Byte 6 names no detector.
    #[error("unknown detector code {code} at byte 6: expected 0 (orb), 1 (sift) or 2 (akaze)")]
    UnknownDetector {
        /// The code found.
        code: u8,
    },
    /// Byte 7 names no descriptor element encoding.
    #[error(
        "unknown descriptor element code {code} at byte 7: expected 0 (u8), 1 (f32) or 2 (f32 as u8)"
    )]
    UnknownElement {
        /// The code found.
        code: u8,
    },
    /// The frame size is zero or larger than any camera.
    #[error("frame size {width}x{height} (bytes 8..16): expected each side in 1..={MAX_SIDE}")]
    FrameSize {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// The keypoint count and the descriptor row count differ.
    #[error(
        "{keypoints} keypoints (bytes 16..20) but {descriptor_rows} descriptor rows (bytes 20..24): expected one descriptor per keypoint"
    )]
    CountsDisagree {
        /// Keypoints announced.
        keypoints: u32,
        /// Descriptor rows announced.
        descriptor_rows: u32,
    },
    /// The descriptors are not those the detector gives.
    #[error(
        "{detector} descriptors of {cols} {element} elements (bytes 7 and 24..28): {detector} gives {expected_cols} {expected_element} elements"
    )]
    DescriptorShape {
        /// The detector the packet names.
        detector: Detector,
        /// Elements per descriptor announced.
        cols: u32,
        /// The element encoding announced.
        element: &'static str,
        /// Elements per descriptor of that detector.
        expected_cols: usize,
        /// The element type of that detector (`u8` or `f32`).
        expected_element: &'static str,
    },
    /// The packet is longer than its header says.
    #[error("feature packet of {len} bytes: its header describes {expected} bytes")]
    TrailingBytes {
        /// Bytes the header describes.
        expected: usize,
        /// Bytes in the packet.
        len: usize,
    },
    /// A keypoint lies outside the frame or is not finite.
    #[error(
        "keypoint {index} (byte {offset}) at ({x}, {y}): expected a finite point inside the {width}x{height} frame"
    )]
    KeypointOutside {
        /// The keypoint's index.
        index: usize,
        /// Where it starts in the packet.
        offset: usize,
        /// Its x, pixels.
        x: f32,
        /// Its y, pixels.
        y: f32,
        /// Frame width, pixels.
        width: u32,
        /// Frame height, pixels.
        height: u32,
    },
    /// A float descriptor element is not finite.
    #[error("descriptor {row} element {col} (byte {offset}) is {value}: expected a finite number")]
    DescriptorNotFinite {
        /// The descriptor's row (keypoint index).
        row: usize,
        /// The element's column.
        col: usize,
        /// Where it starts in the packet.
        offset: usize,
        /// The value found.
        value: f32,
    },
    /// OpenCV could not hold the descriptors (out of memory).
    #[error("OpenCV could not build the {rows}x{cols} descriptor matrix")]
    OpenCv {
        /// Descriptor rows.
        rows: usize,
        /// Elements per row.
        cols: usize,
        /// OpenCV's error.
        #[source]
        source: opencv::Error,
    },
}

/// A cursor over the packet that reports truncation by field and byte.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, what: &'static str, needed: usize) -> Result<&'a [u8], DecodeError> {
        let end = self
            .at
            .checked_add(needed)
            .filter(|&end| end <= self.bytes.len());
        let Some(end) = end else {
            return Err(DecodeError::Truncated {
                what,
                offset: self.at,
                needed,
                len: self.bytes.len(),
            });
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}

fn u32_at(b: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
}

fn f32_at(b: &[u8], i: usize) -> f32 {
    f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
}

/// Whether every float is an integer in 0..=255 that one byte gives back bit for bit (so not
/// `-0.0`).
fn fits_in_bytes(values: &[f32]) -> bool {
    values
        .iter()
        .all(|&v| (0.0..=255.0).contains(&v) && f32::from(v as u8).to_bits() == v.to_bits())
}

impl Features {
    /// The features as a packet (see the [module docs](self) for the layout): 28 bytes, then
    /// 8 bytes per keypoint and its descriptor (32 bytes for ORB, 61 for AKAZE, 128 for SIFT).
    /// [`Features::decode`] gives back the same features, so an estimate from them is the same.
    pub fn encode(&self) -> Vec<u8> {
        let (float, cols) = descriptor_shape(self.detector);
        // `Features` are built only by `Pipeline::features` and `decode`, which both check that
        // the descriptors are a continuous matrix of the detector's shape (or empty).
        let rows = usize::try_from(self.descriptors.rows()).unwrap_or(0);
        let (element, payload): (Element, Vec<u8>) = if rows == 0 {
            (
                if float { Element::F32AsU8 } else { Element::U8 },
                Vec::new(),
            )
        } else if float {
            let values = self.descriptors.data_typed::<f32>().unwrap_or(&[]);
            if fits_in_bytes(values) {
                (Element::F32AsU8, values.iter().map(|&v| v as u8).collect())
            } else {
                (
                    Element::F32,
                    values.iter().flat_map(|v| v.to_le_bytes()).collect(),
                )
            }
        } else {
            (
                Element::U8,
                self.descriptors.data_bytes().unwrap_or(&[]).to_vec(),
            )
        };
        let n = self.points.len();
        let mut out = Vec::with_capacity(HEADER_BYTES + 8 * n + payload.len());
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.push(detector_code(self.detector));
        out.push(element as u8);
        out.extend_from_slice(&self.width().to_le_bytes());
        out.extend_from_slice(&self.height().to_le_bytes());
        for count in [n, rows, cols] {
            out.extend_from_slice(&u32::try_from(count).unwrap_or(u32::MAX).to_le_bytes());
        }
        for p in &self.points {
            out.extend_from_slice(&p.x.to_le_bytes());
            out.extend_from_slice(&p.y.to_le_bytes());
        }
        out.extend_from_slice(&payload);
        out
    }

    /// The features a packet of [`Features::encode`] holds, checked field by field: any other
    /// input is a [`DecodeError`] naming the field and the byte, never a panic. The features
    /// carry no pixels (see [`Features::has_pixels`]).
    pub fn decode(bytes: &[u8]) -> Result<Features, DecodeError> {
        let mut r = Reader { bytes, at: 0 };
        let magic = r.take("magic", 4)?;
        if magic != MAGIC {
            return Err(DecodeError::BadMagic {
                found: [magic[0], magic[1], magic[2], magic[3]],
            });
        }
        let h = r.take("header", HEADER_BYTES - 4)?;
        let version = u16_at(h, 0);
        if version != VERSION {
            return Err(DecodeError::UnsupportedVersion { found: version });
        }
        let detector =
            detector_from_code(h[2]).ok_or(DecodeError::UnknownDetector { code: h[2] })?;
        let element = Element::from_code(h[3]).ok_or(DecodeError::UnknownElement { code: h[3] })?;
        let (width, height) = (u32_at(h, 4), u32_at(h, 8));
        if !(1..=MAX_SIDE).contains(&width) || !(1..=MAX_SIDE).contains(&height) {
            return Err(DecodeError::FrameSize { width, height });
        }
        let (keypoints, descriptor_rows, cols) = (u32_at(h, 12), u32_at(h, 16), u32_at(h, 20));
        if keypoints != descriptor_rows {
            return Err(DecodeError::CountsDisagree {
                keypoints,
                descriptor_rows,
            });
        }
        let (float, expected_cols) = descriptor_shape(detector);
        if cols as usize != expected_cols || (element != Element::U8) != float {
            return Err(DecodeError::DescriptorShape {
                detector,
                cols,
                element: element.name(),
                expected_cols,
                expected_element: if float { "f32" } else { "u8" },
            });
        }
        let n = keypoints as usize;
        let cols = expected_cols;
        // The lengths before any allocation: a hostile count cannot make us allocate more than
        // the packet holds.
        let point_bytes = n.saturating_mul(8);
        let point_at = r.at;
        let raw_points = r.take("keypoints", point_bytes)?;
        let descriptor_bytes = n
            .checked_mul(cols)
            .and_then(|e| e.checked_mul(element.wire_bytes()))
            .unwrap_or(usize::MAX);
        let descriptor_at = r.at;
        let raw_descriptors = r.take("descriptors", descriptor_bytes)?;
        if r.at != bytes.len() {
            return Err(DecodeError::TrailingBytes {
                expected: r.at,
                len: bytes.len(),
            });
        }
        let mut points = Vec::with_capacity(n);
        for index in 0..n {
            let (x, y) = (
                f32_at(raw_points, 8 * index),
                f32_at(raw_points, 8 * index + 4),
            );
            let inside = |v: f32, side: u32| v.is_finite() && v >= 0.0 && v <= side as f32;
            if !(inside(x, width) && inside(y, height)) {
                return Err(DecodeError::KeypointOutside {
                    index,
                    offset: point_at + 8 * index,
                    x,
                    y,
                    width,
                    height,
                });
            }
            points.push(Point2f::new(x, y));
        }
        let descriptors = if n == 0 {
            Mat::default()
        } else {
            let built = match element {
                Element::U8 => owned_mat(n, cols, raw_descriptors),
                Element::F32AsU8 => {
                    let values: Vec<f32> = raw_descriptors.iter().map(|&b| f32::from(b)).collect();
                    owned_mat(n, cols, &values)
                }
                Element::F32 => {
                    let mut values = Vec::with_capacity(n * cols);
                    for (i, chunk) in raw_descriptors.chunks_exact(4).enumerate() {
                        let value = f32_at(chunk, 0);
                        if !value.is_finite() {
                            return Err(DecodeError::DescriptorNotFinite {
                                row: i / cols,
                                col: i % cols,
                                offset: descriptor_at + 4 * i,
                                value,
                            });
                        }
                        values.push(value);
                    }
                    owned_mat(n, cols, &values)
                }
            };
            built.map_err(|source| DecodeError::OpenCv {
                rows: n,
                cols,
                source,
            })?
        };
        Ok(Features {
            points,
            descriptors,
            gray: None,
            width: width as i32,
            height: height as i32,
            detector,
        })
    }
}

/// An owned, continuous `rows × cols` matrix of `data` (row-major).
fn owned_mat<T: core::DataType>(rows: usize, cols: usize, data: &[T]) -> opencv::Result<Mat> {
    let (r, c) = (
        i32::try_from(rows).map_err(|_| too_large(rows))?,
        i32::try_from(cols).map_err(|_| too_large(cols))?,
    );
    Mat::new_rows_cols_with_data(r, c, data)?.try_clone()
}

fn too_large(n: usize) -> opencv::Error {
    opencv::Error::new(core::StsOutOfRange, format!("{n} rows or columns"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Camera, Environment, Pipeline, PipelineOptions, Pose, Renderer, Weather};

    fn features(detector: Detector) -> Features {
        let renderer = Renderer::new(&Environment::Neighborhood, 7).expect("renderer");
        let frame = renderer
            .render(
                &Camera::default(),
                &Pose::new(3.0, 1.0, 12.0, 0.0),
                &Weather::default(),
            )
            .expect("render");
        Pipeline::new(&PipelineOptions::with_detector(detector))
            .expect("pipeline")
            .features(frame.view())
            .expect("features")
    }

    #[test]
    fn decoding_an_encoding_gives_the_same_points_descriptors_size_and_detector() {
        for detector in [Detector::Orb, Detector::Sift, Detector::Akaze] {
            let f = features(detector);
            assert!(f.len() > 100, "{detector}: {f:?}");
            let bytes = f.encode();
            let (float, cols) = descriptor_shape(detector);
            // SIFT's floats are integers 0..=255: one byte each.
            assert_eq!(bytes[7], if float { 2 } else { 0 }, "{detector}");
            assert_eq!(
                bytes.len(),
                HEADER_BYTES + f.len() * (8 + cols),
                "{detector}"
            );
            let g = Features::decode(&bytes).expect("decode");
            assert_eq!(g.detector, f.detector);
            assert_eq!((g.width, g.height), (f.width, f.height));
            assert_eq!(g.points.len(), f.points.len());
            for (a, b) in f.points.iter().zip(&g.points) {
                assert_eq!(
                    (a.x.to_bits(), a.y.to_bits()),
                    (b.x.to_bits(), b.y.to_bits())
                );
            }
            assert_eq!(g.descriptors.typ(), f.descriptors.typ(), "{detector}");
            assert_eq!(
                (g.descriptors.rows(), g.descriptors.cols()),
                (f.descriptors.rows(), f.descriptors.cols())
            );
            assert_eq!(
                g.descriptors.data_bytes().expect("decoded bytes"),
                f.descriptors.data_bytes().expect("detected bytes"),
                "{detector}: descriptors differ"
            );
            assert!(f.has_pixels() && !g.has_pixels());
            assert_eq!(g.encode(), bytes, "{detector}: re-encoding differs");
        }
    }

    #[test]
    fn float_descriptors_that_are_not_bytes_are_sent_as_f32_and_read_back() {
        let mut f = features(Detector::Sift);
        let mut values = f.descriptors.data_typed::<f32>().expect("floats").to_vec();
        values[5] = 0.5;
        values[7] = -0.0;
        f.descriptors = owned_mat(f.len(), 128, &values).expect("mat");
        let bytes = f.encode();
        assert_eq!(bytes[7], 1);
        assert_eq!(bytes.len(), HEADER_BYTES + f.len() * (8 + 4 * 128));
        let g = Features::decode(&bytes).expect("decode");
        let back = g.descriptors.data_typed::<f32>().expect("floats");
        assert_eq!(back[5], 0.5);
        assert_eq!(back[7].to_bits(), (-0.0f32).to_bits());
        assert_eq!(g.encode(), bytes);
    }

    #[test]
    fn featureless_frames_encode_to_the_header_alone() {
        let camera = Camera::default();
        let blank = crate::Image::new(camera.width, camera.height);
        for detector in [Detector::Orb, Detector::Sift, Detector::Akaze] {
            let f = Pipeline::new(&PipelineOptions::with_detector(detector))
                .expect("pipeline")
                .features(blank.view())
                .expect("features");
            assert!(f.is_empty());
            let bytes = f.encode();
            assert_eq!(bytes.len(), HEADER_BYTES, "{detector}");
            let g = Features::decode(&bytes).expect("decode");
            assert!(g.is_empty() && g.detector() == detector);
            assert_eq!((g.width(), g.height()), (camera.width, camera.height));
        }
    }
}
