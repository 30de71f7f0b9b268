//! The RGB buffer a picture is painted into, pixel rectangles on it, and
//! the margin around a picture's content.

use super::error::PlotError;

/// Margin in pixels around a picture's content.
pub(super) const PAD: i32 = 14;

/// A pixel rectangle (top-left corner, size).
#[derive(Debug, Clone, Copy)]
pub(super) struct PixRect {
    pub(super) x: i32,
    pub(super) y: i32,
    pub(super) w: i32,
    pub(super) h: i32,
}

/// An RGB image buffer.
pub(super) struct Canvas {
    pub(super) w: u32,
    pub(super) h: u32,
    pub(super) buf: Vec<u8>,
}

impl Canvas {
    /// A white canvas of `w × h` pixels.
    pub(super) fn new(w: u32, h: u32) -> Self {
        Self {
            w,
            h,
            buf: vec![255; w as usize * h as usize * 3],
        }
    }

    /// Sets pixel `(x, y)` to `c` (nothing outside the canvas).
    pub(super) fn set(&mut self, x: i32, y: i32, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.w && (y as u32) < self.h {
            let k = (y as usize * self.w as usize + x as usize) * 3;
            self.buf[k..k + 3].copy_from_slice(&c);
        }
    }

    /// The canvas as PNG bytes.
    pub(super) fn encode_png(&self) -> Result<Vec<u8>, PlotError> {
        use image::ImageEncoder as _;
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(&self.buf, self.w, self.h, image::ColorType::Rgb8)
            .map_err(|e| PlotError::Encoding(e.to_string()))?;
        Ok(out)
    }
}
