//! COCO uncompressed RLE for masks (DESIGN section 8, the webdataset layout): `{"size": [h, w],
//! "counts": [...]}` with the pixels read column-major (down each column, columns left to right), the
//! first run counting background (so it is 0 when the first pixel is set). `pycocotools.mask.frPyObjects`
//! reads it as is.

use serde::{Deserialize, Serialize};

/// One mask as COCO uncompressed RLE.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rle {
    pub size: [u32; 2],
    pub counts: Vec<u32>,
}

/// Encodes a row-major `w x h` mask (non-zero = set).
pub fn encode_rle(w: u32, h: u32, mask: &[u8]) -> Rle {
    let (w, h) = (w as usize, h as usize);
    debug_assert_eq!(mask.len(), w * h);
    let mut counts = Vec::new();
    let mut current = false;
    let mut run = 0u32;
    for x in 0..w {
        for y in 0..h {
            let set = mask[y * w + x] != 0;
            if set != current {
                counts.push(run);
                run = 0;
                current = set;
            }
            run += 1;
        }
    }
    counts.push(run);
    Rle {
        size: [h as u32, w as u32],
        counts,
    }
}

/// Decodes to a row-major mask of 0/255; `None` when the counts do not sum to `h x w`.
pub fn decode_rle(rle: &Rle) -> Option<Vec<u8>> {
    let (h, w) = (rle.size[0] as usize, rle.size[1] as usize);
    let total: u64 = rle.counts.iter().map(|&c| c as u64).sum();
    if total != (h * w) as u64 {
        return None;
    }
    let mut out = vec![0u8; w * h];
    let mut i = 0usize;
    for (k, &c) in rle.counts.iter().enumerate() {
        if k % 2 == 1 {
            for j in i..i + c as usize {
                let (x, y) = (j / h, j % h);
                out[y * w + x] = 255;
            }
        }
        i += c as usize;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hand_made_mask_has_the_column_major_counts() {
        // 3 wide, 2 high:  row 0 = [1, 0, 0], row 1 = [1, 1, 0]
        // column-major: (0,0)=1 (0,1)=1 (1,0)=0 (1,1)=1 (2,0)=0 (2,1)=0
        let m = [255, 0, 0, 255, 255, 0];
        let r = encode_rle(3, 2, &m);
        assert_eq!(r.size, [2, 3]);
        assert_eq!(r.counts, vec![0, 2, 1, 1, 2]);
        assert_eq!(decode_rle(&r).unwrap(), m.to_vec());
    }

    #[test]
    fn random_masks_round_trip_and_empty_masks_are_one_run() {
        let mut s = 12345u64;
        for _ in 0..50 {
            let (w, h) = (1 + (s % 17) as u32, 1 + (s % 13) as u32);
            let m: Vec<u8> = (0..w * h)
                .map(|_| {
                    s = s
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    if (s >> 60) & 1 == 1 {
                        255
                    } else {
                        0
                    }
                })
                .collect();
            let r = encode_rle(w, h, &m);
            assert_eq!(decode_rle(&r).unwrap(), m);
        }
        assert_eq!(encode_rle(4, 4, &[0; 16]).counts, vec![16]);
        let bad = Rle {
            size: [2, 2],
            counts: vec![1, 1],
        };
        assert!(decode_rle(&bad).is_none());
    }
}
