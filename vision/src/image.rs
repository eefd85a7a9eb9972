//! RGB8 images: an owned [`Image`] and a borrowed [`ImageView`] (for frames living in shared
//! memory), with PNG/JPEG input and output through OpenCV's `imgcodecs`.

use std::path::{Path, PathBuf};

use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};

/// Why an image could not be read, written or viewed.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The buffer length does not match `width · height · 3`.
    #[error(
        "RGB buffer of {len} bytes does not hold a {width}x{height} image (expected {expected})"
    )]
    BufferSize {
        /// The image's width, pixels.
        width: u32,
        /// The image's height, pixels.
        height: u32,
        /// Length of the buffer given, bytes.
        len: usize,
        /// `width · height · 3`, bytes.
        expected: usize,
    },
    /// The file could not be decoded (missing, unreadable, or not an image).
    #[error("cannot read image {}: the file is missing or not an image OpenCV can decode", path.display())]
    Unreadable {
        /// The file that was to be read.
        path: PathBuf,
    },
    /// The file could not be written.
    #[error("cannot write image {}: OpenCV refused (unknown extension or unwritable folder)", path.display())]
    Unwritable {
        /// The file that was to be written.
        path: PathBuf,
    },
    /// An OpenCV call failed.
    #[error("OpenCV failed while {stage} for {}", path.display())]
    OpenCv {
        /// What was being done, e.g. `encoding the image`.
        stage: &'static str,
        /// The file read or written.
        path: PathBuf,
        /// OpenCV's error, with its code and message.
        #[source]
        source: opencv::Error,
    },
}

/// A borrowed RGB8 image, row-major, 3 bytes per pixel, no padding.
#[derive(Debug, Clone, Copy)]
pub struct ImageView<'a> {
    width: u32,
    height: u32,
    data: &'a [u8],
}

impl<'a> ImageView<'a> {
    /// Wraps `data`, checking its length.
    pub fn new(width: u32, height: u32, data: &'a [u8]) -> Result<ImageView<'a>, ImageError> {
        let expected = width as usize * height as usize * 3;
        if data.len() != expected || width == 0 || height == 0 {
            return Err(ImageError::BufferSize {
                width,
                height,
                len: data.len(),
                expected,
            });
        }
        Ok(ImageView {
            width,
            height,
            data,
        })
    }
    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// The pixels, row-major, three bytes (R, G, B) each.
    pub fn data(&self) -> &'a [u8] {
        self.data
    }
    /// The pixel `(x, y)` as `[r, g, b]`; `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        Some([self.data[i], self.data[i + 1], self.data[i + 2]])
    }
    /// Luma (BT.601 integer weights), one byte per pixel.
    pub fn to_gray(&self) -> Vec<u8> {
        self.data
            .chunks_exact(3)
            .map(|p| {
                ((77 * u32::from(p[0]) + 150 * u32::from(p[1]) + 29 * u32::from(p[2]) + 128) >> 8)
                    as u8
            })
            .collect()
    }
    /// Copies the pixels into an image of its own.
    pub fn to_image(&self) -> Image {
        Image {
            width: self.width,
            height: self.height,
            data: self.data.to_vec(),
        }
    }
    /// Writes the image; the format follows the extension (`.png`, `.jpg`, ...).
    pub fn save(&self, path: &Path) -> Result<(), ImageError> {
        let bgr = rgb_to_bgr_mat(self).map_err(|source| ImageError::OpenCv {
            stage: "converting RGB to BGR",
            path: path.to_path_buf(),
            source,
        })?;
        let ok = imgcodecs::imwrite(path, &bgr, &Vector::new()).map_err(|source| {
            ImageError::OpenCv {
                stage: "encoding the image",
                path: path.to_path_buf(),
                source,
            }
        })?;
        if ok {
            Ok(())
        } else {
            Err(ImageError::Unwritable {
                path: path.to_path_buf(),
            })
        }
    }
}

/// An owned RGB8 image, row-major, 3 bytes per pixel, no padding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl Image {
    /// An image of the given size, all black.
    pub fn new(width: u32, height: u32) -> Image {
        Image {
            width,
            height,
            data: vec![0; width as usize * height as usize * 3],
        }
    }
    /// Takes ownership of `data`, checking its length.
    pub fn from_rgb(width: u32, height: u32, data: Vec<u8>) -> Result<Image, ImageError> {
        ImageView::new(width, height, &data)?;
        Ok(Image {
            width,
            height,
            data,
        })
    }
    /// A view of the pixels, without copying them (what the pipeline takes).
    pub fn view(&self) -> ImageView<'_> {
        ImageView {
            width: self.width,
            height: self.height,
            data: &self.data,
        }
    }
    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// The pixels, row-major, three bytes (R, G, B) each.
    pub fn data(&self) -> &[u8] {
        &self.data
    }
    /// The pixels, for writing (e.g. by `Renderer::render_into`).
    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }
    /// Writes the image; the format follows the extension.
    pub fn save(&self, path: &Path) -> Result<(), ImageError> {
        self.view().save(path)
    }
    /// Reads an image file (any format OpenCV decodes), converted to RGB8.
    pub fn load(path: &Path) -> Result<Image, ImageError> {
        let bgr = imgcodecs::imread(path, imgcodecs::IMREAD_COLOR).map_err(|source| {
            ImageError::OpenCv {
                stage: "decoding the image",
                path: path.to_path_buf(),
                source,
            }
        })?;
        if bgr.empty() {
            return Err(ImageError::Unreadable {
                path: path.to_path_buf(),
            });
        }
        mat_to_image(&bgr).map_err(|source| ImageError::OpenCv {
            stage: "converting BGR to RGB",
            path: path.to_path_buf(),
            source,
        })
    }
    /// The sub-image with top-left corner `(x, y)` and size `w × h`; `None` if it does not fit.
    pub fn crop(&self, x: u32, y: u32, w: u32, h: u32) -> Option<Image> {
        if w == 0 || h == 0 || x.checked_add(w)? > self.width || y.checked_add(h)? > self.height {
            return None;
        }
        let mut data = Vec::with_capacity(w as usize * h as usize * 3);
        for row in y..y + h {
            let start = (row as usize * self.width as usize + x as usize) * 3;
            data.extend_from_slice(&self.data[start..start + w as usize * 3]);
        }
        Some(Image {
            width: w,
            height: h,
            data,
        })
    }
}

/// A BGR `Mat` (owned copy) of an RGB view.
pub(crate) fn rgb_to_bgr_mat(view: &ImageView<'_>) -> opencv::Result<Mat> {
    let flat = Mat::from_slice(view.data())?;
    let rgb = flat.reshape(3, view.height() as i32)?;
    let mut bgr = Mat::default();
    imgproc::cvt_color(&rgb, &mut bgr, imgproc::COLOR_RGB2BGR, 0)?;
    Ok(bgr)
}

/// An RGB8 image from a BGR8 `Mat`.
pub(crate) fn mat_to_image(bgr: &Mat) -> opencv::Result<Image> {
    let mut rgb = Mat::default();
    imgproc::cvt_color(bgr, &mut rgb, imgproc::COLOR_BGR2RGB, 0)?;
    let rgb = if rgb.is_continuous() {
        rgb
    } else {
        rgb.try_clone()?
    };
    let data = rgb.data_bytes()?.to_vec();
    Ok(Image {
        width: rgb.cols() as u32,
        height: rgb.rows() as u32,
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_view_rejects_a_buffer_of_the_wrong_length() {
        let buf = vec![0u8; 10];
        let err = ImageView::new(2, 2, &buf).expect_err("10 bytes is not 2x2x3");
        assert!(err.to_string().contains("expected 12"));
    }

    #[test]
    fn saving_and_loading_a_png_keeps_every_pixel() {
        let dir = tempfile::tempdir().expect("temp dir");
        let mut img = Image::new(5, 3);
        for (i, b) in img.data_mut().iter_mut().enumerate() {
            *b = (i * 17 % 251) as u8;
        }
        let path = dir.path().join("x.png");
        img.save(&path).expect("save");
        let back = Image::load(&path).expect("load");
        assert_eq!(back, img);
    }

    #[test]
    fn loading_a_missing_file_names_it() {
        let err = Image::load(Path::new("/nonexistent/frame.png")).expect_err("missing");
        assert!(err.to_string().contains("/nonexistent/frame.png"));
    }

    #[test]
    fn crop_takes_the_right_pixels() {
        let mut img = Image::new(4, 4);
        for (i, b) in img.data_mut().iter_mut().enumerate() {
            *b = i as u8;
        }
        let c = img.crop(1, 2, 2, 2).expect("fits");
        assert_eq!(c.view().pixel(0, 0), img.view().pixel(1, 2));
        assert_eq!(c.view().pixel(1, 1), img.view().pixel(2, 3));
        assert!(img.crop(3, 3, 2, 2).is_none());
    }
}
