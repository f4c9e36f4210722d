//! A small RGB8 drawing surface for previews and contact sheets: rectangles, discs, rings, mask outlines
//! and text in the 3x5 font. Everything clips at the image border.

use super::font::glyph;

/// An RGB8 image, row-major.
#[derive(Debug, Clone)]
pub struct RgbCanvas {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl RgbCanvas {
    pub fn filled(width: u32, height: u32, c: [u8; 3]) -> RgbCanvas {
        RgbCanvas {
            width,
            height,
            data: c.repeat(width as usize * height as usize),
        }
    }

    /// Drops the alpha channel of an RGBA8 image.
    pub fn from_rgba(img: &crate::util::image_file::Rgba8) -> RgbCanvas {
        RgbCanvas {
            width: img.width,
            height: img.height,
            data: img
                .data
                .chunks_exact(4)
                .flat_map(|p| [p[0], p[1], p[2]])
                .collect(),
        }
    }

    #[inline]
    pub fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && x < self.width as i64 && y < self.height as i64 {
            let p = (y as usize * self.width as usize + x as usize) * 3;
            self.data[p..p + 3].copy_from_slice(&c);
        }
    }

    /// Blends `c` over the pixel with opacity `a` in [0, 1].
    pub fn blend(&mut self, x: i64, y: i64, c: [u8; 3], a: f32) {
        if x >= 0 && y >= 0 && x < self.width as i64 && y < self.height as i64 {
            let p = (y as usize * self.width as usize + x as usize) * 3;
            for (d, &ck) in self.data[p..p + 3].iter_mut().zip(&c) {
                *d = (*d as f32 * (1.0 - a) + ck as f32 * a).round() as u8;
            }
        }
    }

    pub fn rect(&mut self, x: i64, y: i64, w: i64, h: i64, c: [u8; 3]) {
        for yy in y..y + h {
            for xx in x..x + w {
                self.put(xx, yy, c);
            }
        }
    }

    /// A filled disc of radius `r` centred on image point (u, v) (continuous coordinates).
    pub fn disc(&mut self, u: f64, v: f64, r: f64, c: [u8; 3]) {
        self.ring_or_disc(u, v, 0.0, r, c);
    }

    /// A ring between radii `r0` and `r1`.
    pub fn ring(&mut self, u: f64, v: f64, r0: f64, r1: f64, c: [u8; 3]) {
        self.ring_or_disc(u, v, r0, r1, c);
    }

    fn ring_or_disc(&mut self, u: f64, v: f64, r0: f64, r1: f64, c: [u8; 3]) {
        let (x0, x1) = ((u - r1).floor() as i64, (u + r1).ceil() as i64);
        let (y0, y1) = ((v - r1).floor() as i64, (v + r1).ceil() as i64);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = ((x as f64 + 0.5 - u).powi(2) + (y as f64 + 0.5 - v).powi(2)).sqrt();
                if d <= r1 && d >= r0 {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// Draws the boundary pixels of a mask (set pixels with an unset 4-neighbour or at the border);
    /// with `dotted`, every other boundary pixel.
    pub fn outline(&mut self, mask: &[u8], c: [u8; 3], dotted: bool) {
        let (w, h) = (self.width as i64, self.height as i64);
        let at =
            |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && mask[(y * w + x) as usize] != 0;
        for y in 0..h {
            for x in 0..w {
                if !at(x, y) || (dotted && (x + y) % 2 == 1) {
                    continue;
                }
                if !at(x - 1, y) || !at(x + 1, y) || !at(x, y - 1) || !at(x, y + 1) {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// Text in the 3x5 font, `scale` pixels per font pixel, top-left at (x, y).
    pub fn text(&mut self, x: i64, y: i64, text: &str, scale: i64, c: [u8; 3]) {
        for (k, ch) in text.chars().enumerate() {
            for (row, bits) in glyph(ch).iter().enumerate() {
                for (col, b) in bits.bytes().enumerate() {
                    if b == b'#' {
                        self.rect(
                            x + (k as i64 * 4 + col as i64) * scale,
                            y + row as i64 * scale,
                            scale,
                            scale,
                            c,
                        );
                    }
                }
            }
        }
    }

    /// The width in pixels of `text` at `scale`.
    pub fn text_width(text: &str, scale: i64) -> i64 {
        text.chars().count() as i64 * 4 * scale
    }

    pub fn to_png(&self) -> Vec<u8> {
        crate::util::png_frame::encode_png(
            self.width,
            self.height,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            &self.data,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outline_of_a_square_is_its_border() {
        let mut c = RgbCanvas::filled(6, 6, [0, 0, 0]);
        let mut mask = vec![0u8; 36];
        for y in 1..5 {
            for x in 1..5 {
                mask[y * 6 + x] = 255;
            }
        }
        c.outline(&mask, [255, 0, 0], false);
        let red = |x: usize, y: usize| c.data[(y * 6 + x) * 3] == 255;
        assert!(red(1, 1) && red(4, 1) && red(1, 4) && red(2, 1));
        assert!(!red(2, 2) && !red(3, 3) && !red(0, 0));
        // 16 mask pixels, 4 inner: 12 on the boundary.
        let n = (0..36).filter(|p| c.data[p * 3] == 255).count();
        assert_eq!(n, 12);
    }
}
