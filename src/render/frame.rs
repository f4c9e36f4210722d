//! What the geometry passes return, as CPU images, and the CPU geometry that plans them.
//!
//! A [`GeometryFrame`] holds the instance-id buffer, the scene depth (camera Z in mm), each instance's
//! silhouette inside the image, and each instance's *whole* silhouette summarised as bop_toolkit's
//! `calc_gt_info` sees it: drawn on a canvas three times the image size (`[-W, 2W) x [-H, 2H)`), so that
//! `px_count_all` and `bbox_obj` count the part that leaves the image too.

use crate::geometry::{Camera, Pose};
use glam::DVec3;

/// One posed mesh of a scene: `mesh` is the key it was uploaded under.
#[derive(Debug, Clone, Copy)]
pub struct DrawInstance {
    pub mesh: u64,
    pub pose: Pose,
}

/// A set of pixels, one bit each, row-major (`pixel = j * width + i`, bit `pixel % 32` of word `pixel / 32`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BitMask {
    pub width: u32,
    pub height: u32,
    words: Vec<u32>,
}

/// An inclusive pixel rectangle in image coordinates (may reach outside the image).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelBox {
    pub x_min: i64,
    pub y_min: i64,
    pub x_max: i64,
    pub y_max: i64,
}

impl PixelBox {
    /// bop_toolkit's `[x, y, w, h]` with `w = x_max - x_min` and `h = y_max - y_min` (`misc.calc_2d_bbox`).
    pub fn bop(&self) -> [i64; 4] {
        [
            self.x_min,
            self.y_min,
            self.x_max - self.x_min,
            self.y_max - self.y_min,
        ]
    }

    fn include(b: Option<PixelBox>, x: i64, y: i64) -> PixelBox {
        match b {
            None => PixelBox {
                x_min: x,
                y_min: y,
                x_max: x,
                y_max: y,
            },
            Some(b) => PixelBox {
                x_min: b.x_min.min(x),
                y_min: b.y_min.min(y),
                x_max: b.x_max.max(x),
                y_max: b.y_max.max(y),
            },
        }
    }
}

impl BitMask {
    /// The number of `u32` words a `width x height` mask takes.
    pub fn word_count(width: u32, height: u32) -> usize {
        (width as usize * height as usize).div_ceil(32)
    }

    /// Wraps words read back from the renderer; `None` when their number does not fit the size.
    pub fn from_words(width: u32, height: u32, words: Vec<u32>) -> Option<BitMask> {
        (words.len() == Self::word_count(width, height)).then_some(BitMask {
            width,
            height,
            words,
        })
    }

    /// A mask from one byte per pixel (non-zero = set).
    pub fn from_bytes(width: u32, height: u32, bytes: &[u8]) -> BitMask {
        let mut words = vec![0u32; Self::word_count(width, height)];
        for (p, &b) in bytes.iter().enumerate() {
            if b != 0 {
                words[p / 32] |= 1 << (p % 32);
            }
        }
        BitMask {
            width,
            height,
            words,
        }
    }

    #[inline]
    pub fn get(&self, i: u32, j: u32) -> bool {
        let p = j as usize * self.width as usize + i as usize;
        self.words[p / 32] >> (p % 32) & 1 == 1
    }

    /// The number of set pixels.
    pub fn count(&self) -> u64 {
        self.words.iter().map(|w| w.count_ones() as u64).sum()
    }

    /// One byte per pixel, 255 where set (the BOP mask PNG values).
    pub fn to_bytes(&self) -> Vec<u8> {
        let n = self.width as usize * self.height as usize;
        let mut out = vec![0u8; n];
        for p in self.ones() {
            out[p] = 255;
        }
        out
    }

    /// The set pixels' row-major indices, in order (words without a set bit are skipped whole).
    pub fn ones(&self) -> impl Iterator<Item = usize> + '_ {
        self.words.iter().enumerate().flat_map(|(k, &word)| {
            let mut bits = word;
            std::iter::from_fn(move || {
                (bits != 0).then(|| {
                    let p = k * 32 + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    p
                })
            })
        })
    }

    /// The bounding box of the set pixels, shifted by `(ox, oy)` (the mask's origin in image pixels).
    pub fn bbox(&self, ox: i64, oy: i64) -> Option<PixelBox> {
        let w = self.width as usize;
        let mut b = None;
        for (k, &word) in self.words.iter().enumerate() {
            let mut bits = word;
            while bits != 0 {
                let p = k * 32 + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                b = Some(PixelBox::include(
                    b,
                    (p % w) as i64 + ox,
                    (p / w) as i64 + oy,
                ));
            }
        }
        b
    }
}

/// The whole silhouette of one instance on bop_toolkit's 3x canvas: its pixel count (`px_count_all`) and
/// bounding box in image coordinates (`bbox_obj`, before the `px_count_visib > 0` rule).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FullSilhouette {
    pub px_count: u64,
    pub bbox: Option<PixelBox>,
}

/// The buffers of one geometry frame. `ids` holds instance index + 1 (0 = background; the nearest
/// surface wins, the lower instance on exact ties), `depth` the camera Z in mm (0 = background),
/// `masks[k]` instance k's full silhouette inside the image, `full[k]` its whole silhouette, and
/// `instance_depth[k]` (when asked for) the Z of instance k drawn alone (0 outside it).
#[derive(Debug, Clone)]
pub struct GeometryFrame {
    pub width: u32,
    pub height: u32,
    pub ids: Vec<u32>,
    pub depth: Vec<f32>,
    pub masks: Vec<BitMask>,
    pub full: Vec<FullSilhouette>,
    pub instance_depth: Option<Vec<Vec<f32>>>,
}

/// The exclusive visible masks of a frame's first instances, from one pass over the id buffer.
#[derive(Debug, Clone)]
pub struct VisibleMasks {
    /// 0/255 per pixel, one per instance.
    pub masks: Vec<Vec<u8>>,
    /// Set pixels per instance.
    pub counts: Vec<u64>,
    /// Bounding box of the set pixels per instance.
    pub boxes: Vec<Option<PixelBox>>,
}

impl GeometryFrame {
    /// The exclusive visible mask of instance `k` (0/255 per pixel): pixels where it is the nearest surface.
    pub fn visible_mask(&self, k: usize) -> Vec<u8> {
        let id = k as u32 + 1;
        self.ids
            .iter()
            .map(|&v| if v == id { 255 } else { 0 })
            .collect()
    }

    /// [`GeometryFrame::visible_mask`] of instances `0..n` with their pixel counts and boxes, in one
    /// pass over the id buffer, run by run: each row is cut into runs of one id, and a run of instance k
    /// is filled, counted and added to k's box at once.
    pub fn visible_masks(&self, n: usize) -> VisibleMasks {
        let w = self.width as usize;
        let mut masks: Vec<Vec<u8>> = (0..n).map(|_| vec![0u8; self.ids.len()]).collect();
        let mut counts = vec![0u64; n];
        let mut boxes: Vec<Option<PixelBox>> = vec![None; n];
        for (j, row) in self.ids.chunks_exact(w.max(1)).enumerate() {
            let mut start = 0;
            while start < row.len() {
                let id = row[start];
                let len = row[start..].iter().take_while(|&&x| x == id).count();
                let k = id as usize;
                if k != 0 && k <= n {
                    let first = j * w + start;
                    masks[k - 1][first..first + len].fill(255);
                    counts[k - 1] += len as u64;
                    let b = PixelBox::include(boxes[k - 1], start as i64, j as i64);
                    boxes[k - 1] = Some(PixelBox::include(
                        Some(b),
                        (start + len - 1) as i64,
                        j as i64,
                    ));
                }
                start += len;
            }
        }
        VisibleMasks {
            masks,
            counts,
            boxes,
        }
    }
}

/// Where an instance's whole silhouette must be drawn to be counted as bop_toolkit counts it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SilhouetteWindow {
    /// The projected bounding box lies inside the image: the in-image silhouette is the whole one.
    InsideImage,
    /// Draw on the window `[ox, ox + w) x [oy, oy + h)` of image pixels (inside the 3x canvas).
    Window { ox: i64, oy: i64, w: u32, h: u32 },
    /// Nothing of the object can land on the 3x canvas.
    Empty,
}

/// The 8 corners of the box `[lo, hi]`.
fn box_corners(lo: DVec3, hi: DVec3) -> [DVec3; 8] {
    std::array::from_fn(|c| {
        DVec3::new(
            if c & 1 == 0 { lo.x } else { hi.x },
            if c & 2 == 0 { lo.y } else { hi.y },
            if c & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

/// Whether every corner of the model-frame box `[lo, hi]`, posed by `pose` (model to camera), lies
/// beyond the near plane at Z = `near`: then the near plane clips nothing of what the box holds and the
/// camera is outside it.
pub fn beyond_near_plane(pose: &Pose, lo: DVec3, hi: DVec3, near: f64) -> bool {
    box_corners(lo, hi).iter().all(|&p| pose.apply(p).z > near)
}

/// Plans the silhouette canvas of an object whose model-frame bounding box is `[lo, hi]`: the projected
/// corners decide whether the silhouette can leave the image; if it can, the window is the corners'
/// pixel range (rounded outwards) clipped to the 3x canvas, or the whole 3x canvas when a corner lies
/// behind the near plane.
pub fn silhouette_window(
    camera: &Camera,
    pose: &Pose,
    lo: DVec3,
    hi: DVec3,
    near: f64,
) -> SilhouetteWindow {
    let (w, h) = (camera.width as i64, camera.height as i64);
    let whole = SilhouetteWindow::Window {
        ox: -w,
        oy: -h,
        w: 3 * camera.width,
        h: 3 * camera.height,
    };
    if !beyond_near_plane(pose, lo, hi, near) {
        return whole;
    }
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in box_corners(lo, hi) {
        let uv = camera.project(pose.apply(p));
        u0 = u0.min(uv.x);
        v0 = v0.min(uv.y);
        u1 = u1.max(uv.x);
        v1 = v1.max(uv.y);
    }
    // Pixels whose centres can be covered: floor(u0) ..= floor(u1) (one extra pixel of margin each side).
    let (i0, j0) = (u0.floor() as i64 - 1, v0.floor() as i64 - 1);
    let (i1, j1) = (u1.floor() as i64 + 1, v1.floor() as i64 + 1);
    if i0 >= 0 && j0 >= 0 && i1 < w && j1 < h {
        return SilhouetteWindow::InsideImage;
    }
    let (ci0, cj0) = (i0.max(-w), j0.max(-h));
    let (ci1, cj1) = (i1.min(2 * w - 1), j1.min(2 * h - 1));
    if ci0 > ci1 || cj0 > cj1 {
        return SilhouetteWindow::Empty;
    }
    SilhouetteWindow::Window {
        ox: ci0,
        oy: cj0,
        w: (ci1 - ci0 + 1) as u32,
        h: (cj1 - cj0 + 1) as u32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    #[test]
    fn bit_mask_counts_boxes_and_bytes_agree() {
        let (w, h) = (37u32, 5u32);
        let bytes: Vec<u8> = (0..w * h)
            .map(|p| if p % 7 == 3 && p > 40 { 1 } else { 0 })
            .collect();
        let m = BitMask::from_bytes(w, h, &bytes);
        assert_eq!(m.count(), bytes.iter().filter(|&&b| b != 0).count() as u64);
        let back = m.to_bytes();
        for (a, b) in back.iter().zip(&bytes) {
            assert_eq!(*a != 0, *b != 0);
        }
        // Brute-force bbox.
        let set: Vec<(i64, i64)> = (0..w * h)
            .filter(|&p| bytes[p as usize] != 0)
            .map(|p| ((p % w) as i64, (p / w) as i64))
            .collect();
        let b = m.bbox(-3, 10).unwrap();
        assert_eq!(b.x_min, set.iter().map(|p| p.0).min().unwrap() - 3);
        assert_eq!(b.x_max, set.iter().map(|p| p.0).max().unwrap() - 3);
        assert_eq!(b.y_min, set.iter().map(|p| p.1).min().unwrap() + 10);
        assert_eq!(b.y_max, set.iter().map(|p| p.1).max().unwrap() + 10);
        assert_eq!(b.bop()[2], b.x_max - b.x_min);
        assert!(BitMask::from_words(w, h, vec![0; 3]).is_none());
    }

    #[test]
    fn visible_masks_equal_one_instance_at_a_time() {
        // Runs of ids 0..=4 (4 is beyond n = 3: a distractor) of random lengths across rows.
        let (w, h) = (53u32, 17u32);
        let mut ids = Vec::new();
        let mut state = 7u64;
        while ids.len() < (w * h) as usize {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let (id, len) = ((state >> 33) % 5, 1 + (state >> 40) % 23);
            ids.extend(std::iter::repeat_n(id as u32, len as usize));
        }
        ids.truncate((w * h) as usize);
        let frame = GeometryFrame {
            width: w,
            height: h,
            ids,
            depth: vec![0.0; (w * h) as usize],
            masks: Vec::new(),
            full: Vec::new(),
            instance_depth: None,
        };
        let v = frame.visible_masks(3);
        for k in 0..3 {
            let one = frame.visible_mask(k);
            assert_eq!(v.masks[k], one, "instance {k}");
            let set: Vec<(i64, i64)> = (0..w * h)
                .filter(|&p| one[p as usize] != 0)
                .map(|p| ((p % w) as i64, (p / w) as i64))
                .collect();
            assert_eq!(v.counts[k], set.len() as u64);
            let b = v.boxes[k].unwrap();
            assert_eq!(b.x_min, set.iter().map(|p| p.0).min().unwrap());
            assert_eq!(b.x_max, set.iter().map(|p| p.0).max().unwrap());
            assert_eq!(b.y_min, set.iter().map(|p| p.1).min().unwrap());
            assert_eq!(b.y_max, set.iter().map(|p| p.1).max().unwrap());
        }
        assert!(frame.visible_masks(0).masks.is_empty());
    }

    #[test]
    fn silhouette_windows() {
        let cam = Camera::LINEMOD;
        let (lo, hi) = (DVec3::splat(-10.0), DVec3::splat(10.0));
        let at = |x: f64, y: f64, z: f64| Pose::new(DMat3::IDENTITY, DVec3::new(x, y, z));
        assert_eq!(
            silhouette_window(&cam, &at(0.0, 0.0, 500.0), lo, hi, 1.0),
            SilhouetteWindow::InsideImage
        );
        // Half out on the left: the window starts left of the image and ends inside it.
        match silhouette_window(&cam, &at(-290.0, 0.0, 500.0), lo, hi, 1.0) {
            SilhouetteWindow::Window { ox, w, .. } => {
                assert!(ox < 0 && ox + (w as i64) < 640, "{ox} {w}");
            }
            other => panic!("{other:?}"),
        }
        // Behind the near plane: the whole 3x canvas.
        assert_eq!(
            silhouette_window(&cam, &at(0.0, 0.0, 5.0), lo, hi, 1.0),
            SilhouetteWindow::Window {
                ox: -640,
                oy: -480,
                w: 1920,
                h: 1440
            }
        );
        // Far outside even the 3x canvas.
        assert_eq!(
            silhouette_window(&cam, &at(5000.0, 0.0, 500.0), lo, hi, 1.0),
            SilhouetteWindow::Empty
        );
    }
}
