//! A contact sheet: rendered images in a grid, each with its keypoints — visible ones (V = 1) coloured by
//! importance (dark blue to yellow), self-occluded ones (V_in = 0) orange, ones hidden by other objects or
//! outside the mask (V_ex = 0, V_in = 1) red — and a legend.

use super::canvas::RgbCanvas;
use super::preview::{keypoint_colour, PreviewColour};

/// One tile: the image and its instances' keypoints `(u, v, v_ex, v_in, importance, max importance of the
/// instance)` in image pixels.
pub struct Tile {
    pub image: RgbCanvas,
    pub keypoints: Vec<(f32, f32, u8, u8, f32, f32)>,
}

const ORANGE: [u8; 3] = [255, 150, 20];
const RED: [u8; 3] = [230, 40, 40];

/// Lays `tiles` out `cols` wide, each downscaled by `shrink` (box filter), with a legend below.
pub fn contact_sheet(tiles: &[Tile], cols: usize, shrink: u32) -> RgbCanvas {
    let shrink = shrink.max(1);
    let (tw, th) = tiles.first().map_or((1, 1), |t| {
        (t.image.width / shrink, t.image.height / shrink)
    });
    let rows = tiles.len().div_ceil(cols.max(1));
    let gap = 4;
    let legend_h = 24;
    let width = cols as u32 * (tw + gap) + gap;
    let height = rows as u32 * (th + gap) + gap + legend_h;
    let mut sheet = RgbCanvas::filled(width, height, [24, 24, 24]);
    for (n, t) in tiles.iter().enumerate() {
        let (ox, oy) = (
            gap + (n % cols) as u32 * (tw + gap),
            gap + (n / cols) as u32 * (th + gap),
        );
        for y in 0..th {
            for x in 0..tw {
                let mut acc = [0u32; 3];
                for dy in 0..shrink {
                    for dx in 0..shrink {
                        let (sx, sy) = (x * shrink + dx, y * shrink + dy);
                        let p = ((sy * t.image.width + sx) * 3) as usize;
                        for (a, &v) in acc.iter_mut().zip(&t.image.data[p..p + 3]) {
                            *a += v as u32;
                        }
                    }
                }
                let s = shrink * shrink;
                sheet.put(
                    (ox + x) as i64,
                    (oy + y) as i64,
                    acc.map(|v| ((v + s / 2) / s) as u8),
                );
            }
        }
        let f = shrink as f64;
        // Hidden first, visible on top.
        let mut kps: Vec<&(f32, f32, u8, u8, f32, f32)> = t.keypoints.iter().collect();
        kps.sort_by_key(|k| k.2 & k.3);
        for &&(u, v, v_ex, v_in, imp, max_imp) in &kps {
            if !(u.is_finite() && v.is_finite()) {
                continue;
            }
            let (x, y) = (ox as f64 + u as f64 / f, oy as f64 + v as f64 / f);
            if x < ox as f64 || y < oy as f64 || x >= (ox + tw) as f64 || y >= (oy + th) as f64 {
                continue;
            }
            match (v_ex != 0, v_in != 0) {
                (true, true) => {
                    let c = keypoint_colour(PreviewColour::Importance, 1, 1, imp, max_imp);
                    sheet.disc(x, y, 1.6, c);
                }
                (_, false) => sheet.disc(x, y, 0.9, ORANGE),
                (false, true) => sheet.disc(x, y, 1.2, RED),
            }
        }
    }
    let y = (height - legend_h + 8) as i64;
    let mut x = gap as i64 + 4;
    for (c, text) in [
        (
            keypoint_colour(PreviewColour::Importance, 1, 1, 1.0, 1.0),
            "visible, high importance",
        ),
        (
            keypoint_colour(PreviewColour::Importance, 1, 1, 0.0, 1.0),
            "visible, low importance",
        ),
        (ORANGE, "self-occluded (v_in=0)"),
        (RED, "occluded by others (v_ex=0)"),
    ] {
        sheet.disc(x as f64 + 3.0, y as f64 + 5.0, 3.0, c);
        sheet.text(x + 10, y + 1, text, 2, [230, 230, 230]);
        x += 10 + RgbCanvas::text_width(text, 2) + 24;
    }
    sheet
}
