//! 8-bit grey PNGs of masks, encoded run by run: the image data (each row a filter byte 0, "None", and
//! its pixels) is cut into runs of one byte value, and each run becomes a literal followed by copies
//! of distance 1 in one fixed-Huffman deflate block (RFC 1951 section 3.2.6); the zlib trailer's
//! Adler-32 is summed per run in closed form. A mask is mostly long runs of 0 (outside the object) and
//! 255, so the cost is per run, not per pixel: rows are scanned eight bytes at a time for the end of a
//! run, and nothing else touches the pixels.
//!
//! Why not the `png` crate: its fastest mode (fdeflate, which also codes runs of zeros and nothing
//! else) filters, copies and checksums every byte; on the benchmark's 640 x 480 masks this writer takes
//! a fraction of its time for files of about the same size (BENCHMARKS.md, "pipeline"). The files are
//! ordinary PNGs; the tests decode them with the `png` crate and check the zlib stream (Adler-32
//! included) with flate2.

/// The zlib stream's largest copy (RFC 1951: lengths 3 to 258).
const MAX_COPY: usize = 258;
/// The modulus of Adler-32.
const ADLER_MOD: u64 = 65521;

/// Encodes `data` (`width x height`, one byte per pixel) as an 8-bit grey PNG with no ancillary
/// chunks (the same pixels give the same bytes).
///
/// Panics if `data` holds fewer than `width x height` bytes (a caller's bug).
pub fn encode_mask_png(width: u32, height: u32, data: &[u8]) -> Vec<u8> {
    let (w, h) = (width as usize, height as usize);
    assert!(data.len() >= w * h, "a {w}x{h} mask needs {} bytes", w * h);
    let mut z = RunDeflate::new();
    for row in data[..w * h].chunks_exact(w.max(1)).take(h) {
        z.run(0, 1); // the row's filter type: None
        let mut i = 0;
        while i < row.len() {
            let len = run_length(&row[i..]);
            z.run(row[i], len);
            i += len;
        }
    }
    let idat = z.finish();

    let mut out = Vec::with_capacity(idat.len() + 64);
    out.extend_from_slice(b"\x89PNG\r\n\x1a\n");
    let mut ihdr = [0u8; 13];
    ihdr[..4].copy_from_slice(&width.to_be_bytes());
    ihdr[4..8].copy_from_slice(&height.to_be_bytes());
    ihdr[8] = 8; // bit depth; colour type 0 (grey), compression 0, filter 0, no interlace
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &idat);
    chunk(&mut out, b"IEND", &[]);
    out
}

/// The number of bytes at the start of `s` (not empty) equal to its first: 32 bytes at a time while
/// they all are, then eight at a time.
fn run_length(s: &[u8]) -> usize {
    let v = s[0];
    let splat = u64::from_ne_bytes([v; 8]);
    let word = |b: &[u8]| u64::from_ne_bytes(b.try_into().expect("eight bytes")) ^ splat;
    let mut n = 0;
    for block in s.chunks_exact(32) {
        let differ =
            word(&block[..8]) | word(&block[8..16]) | word(&block[16..24]) | word(&block[24..]);
        if differ != 0 {
            break;
        }
        n += 32;
    }
    let mut words = s[n..].chunks_exact(8);
    for w in &mut words {
        let x = word(w);
        if x != 0 {
            // The first differing byte in memory order.
            let byte = if cfg!(target_endian = "little") {
                x.trailing_zeros()
            } else {
                x.leading_zeros()
            } / 8;
            return n + byte as usize;
        }
        n += 8;
    }
    n + words.remainder().iter().take_while(|&&b| b == v).count()
}

/// Appends one PNG chunk: length, type, data and the CRC-32 of type and data.
fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32fast::hash(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// A zlib stream of one fixed-Huffman block, fed run by run.
struct RunDeflate {
    out: Vec<u8>,
    bits: u64,
    nbits: u32,
    /// The last byte written to the stream (a copy of distance 1 repeats it).
    last: Option<u8>,
    /// The run not yet coded: consecutive calls with one value merge.
    pending: Option<(u8, usize)>,
    adler_a: u64,
    adler_b: u64,
}

impl RunDeflate {
    fn new() -> RunDeflate {
        let mut z = RunDeflate {
            // zlib header: deflate, 32 KiB window, no dictionary, "fastest" (0x7801 is a multiple of 31).
            out: vec![0x78, 0x01],
            bits: 0,
            nbits: 0,
            last: None,
            pending: None,
            adler_a: 1,
            adler_b: 0,
        };
        z.put(1, 1); // BFINAL
        z.put(1, 2); // BTYPE 01: fixed Huffman codes
        z
    }

    /// `n` more bytes of value `v`.
    fn run(&mut self, v: u8, n: usize) {
        match &mut self.pending {
            Some((pv, pn)) if *pv == v => *pn += n,
            _ => {
                self.flush_run();
                self.pending = Some((v, n));
            }
        }
    }

    fn flush_run(&mut self) {
        let Some((v, mut n)) = self.pending.take() else {
            return;
        };
        self.adler_run(v, n as u64);
        if self.last != Some(v) {
            self.literal(v);
            n -= 1;
        }
        while n >= 3 {
            let len = n.min(MAX_COPY);
            self.copy(len);
            n -= len;
        }
        for _ in 0..n {
            self.literal(v);
        }
        self.last = Some(v);
    }

    /// Adler-32 over `n` bytes of value `v`: `a` grows by `n v`, `b` by `n a + v n (n + 1) / 2`.
    fn adler_run(&mut self, v: u8, n: u64) {
        let v = v as u64;
        let (nm, tri) = (n % ADLER_MOD, (n * (n + 1) / 2) % ADLER_MOD);
        self.adler_b = (self.adler_b + nm * self.adler_a + v * tri) % ADLER_MOD;
        self.adler_a = (self.adler_a + nm * v) % ADLER_MOD;
    }

    fn literal(&mut self, v: u8) {
        let (code, len) = fixed_code(v as u16);
        self.put(code, len);
    }

    /// A copy of `len` (3 to 258) bytes from distance 1.
    fn copy(&mut self, len: usize) {
        let (symbol, extra, extra_bits) = length_symbol(len);
        let (code, code_len) = fixed_code(symbol);
        self.put(code, code_len);
        self.put(extra, extra_bits);
        self.put(0, 5); // distance code 0 (distance 1), no extra bits
    }

    /// Appends the low `n` bits of `v` (LSB first, deflate's bit order).
    fn put(&mut self, v: u32, n: u32) {
        self.bits |= (v as u64) << self.nbits;
        self.nbits += n;
        if self.nbits >= 32 {
            self.out
                .extend_from_slice(&(self.bits as u32).to_le_bytes());
            self.bits >>= 32;
            self.nbits -= 32;
        }
    }

    fn finish(mut self) -> Vec<u8> {
        self.flush_run();
        let (code, len) = fixed_code(256); // end of block
        self.put(code, len);
        while self.nbits > 0 {
            self.out.push(self.bits as u8);
            self.bits >>= 8;
            self.nbits = self.nbits.saturating_sub(8);
        }
        let adler = ((self.adler_b << 16) | self.adler_a) as u32;
        self.out.extend_from_slice(&adler.to_be_bytes());
        self.out
    }
}

/// The fixed Huffman code of literal/length symbol `s` (0 to 287), bit-reversed for LSB-first
/// output, and its length.
fn fixed_code(s: u16) -> (u32, u32) {
    let (code, len) = match s {
        0..=143 => (0x30 + s as u32, 8),
        144..=255 => (0x190 + (s as u32 - 144), 9),
        256..=279 => (s as u32 - 256, 7),
        _ => (0xC0 + (s as u32 - 280), 8),
    };
    (code.reverse_bits() >> (32 - len), len)
}

/// The length symbol (257 to 285) of a copy of `len` bytes, its extra bits' value and count.
fn length_symbol(len: usize) -> (u16, u32, u32) {
    const BASE: [u16; 29] = [
        3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115,
        131, 163, 195, 227, 258,
    ];
    const EXTRA: [u32; 29] = [
        0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0,
    ];
    let len = len as u16;
    let i = BASE.partition_point(|&b| b <= len) - 1;
    (257 + i as u16, (len - BASE[i]) as u32, EXTRA[i])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    /// The PNG's pixels as the `png` crate decodes them, after checking that its zlib stream (header and
    /// Adler-32 included) inflates with flate2 to the rows with filter byte 0.
    fn decode(png_bytes: &[u8], w: usize, h: usize, data: &[u8]) -> Vec<u8> {
        let idat_len = u32::from_be_bytes(png_bytes[33..37].try_into().unwrap()) as usize;
        assert_eq!(&png_bytes[37..41], b"IDAT");
        let mut raw = Vec::new();
        flate2::read::ZlibDecoder::new(&png_bytes[41..41 + idat_len])
            .read_to_end(&mut raw)
            .expect("a valid zlib stream with a correct Adler-32");
        let want: Vec<u8> = data
            .chunks_exact(w.max(1))
            .take(h)
            .flat_map(|row| std::iter::once(0).chain(row.iter().copied()))
            .collect();
        assert_eq!(raw, want);
        crate::dataset::mask_png::decode_mask_png(png_bytes)
            .expect("the png crate decodes it")
            .data
    }

    #[test]
    fn masks_decode_to_their_pixels() {
        let mut state = 11u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            state >> 33
        };
        let mut cases: Vec<(usize, usize, Vec<u8>)> = vec![
            (1, 1, vec![0]),
            (1, 1, vec![255]),
            (640, 480, vec![0; 640 * 480]),
            (640, 480, vec![255; 640 * 480]),
            (7, 3, (0..21).map(|i| (i * 37) as u8).collect()),
            (
                1,
                300,
                (0..300).map(|i| if i % 3 == 0 { 255 } else { 0 }).collect(),
            ),
            (
                300,
                1,
                (0..300)
                    .map(|i| if i / 10 % 2 == 0 { 255 } else { 0 })
                    .collect(),
            ),
        ];
        // Blobs (a disc per case) with random runs of every length, grey values, odd sizes.
        for _ in 0..30 {
            let (w, h) = (1 + next() as usize % 200, 1 + next() as usize % 120);
            let (cx, cy, r) = (next() % w as u64, next() % h as u64, 1 + next() % 60);
            let mut d = vec![0u8; w * h];
            for (p, v) in d.iter_mut().enumerate() {
                let (x, y) = ((p % w) as i64 - cx as i64, (p / w) as i64 - cy as i64);
                if x * x + y * y <= (r * r) as i64 {
                    *v = 255;
                }
                if next() % 97 == 0 {
                    *v = next() as u8;
                }
            }
            cases.push((w, h, d));
        }
        for (w, h, data) in cases {
            let png = encode_mask_png(w as u32, h as u32, &data);
            assert_eq!(decode(&png, w, h, &data), data, "{w}x{h}");
        }
    }

    #[test]
    fn a_mask_is_about_as_small_as_fdeflates() {
        let (w, h) = (640usize, 480usize);
        let data: Vec<u8> = (0..w * h)
            .map(|p| {
                let (x, y) = ((p % w) as f64 - 300.0, (p / w) as f64 - 200.0);
                if x * x / 9000.0 + y * y / 4000.0 <= 1.0 {
                    255
                } else {
                    0
                }
            })
            .collect();
        let ours = encode_mask_png(w as u32, h as u32, &data).len();
        let fdeflate = crate::util::png_frame::encode_gray_png(
            w as u32,
            h as u32,
            png::BitDepth::Eight,
            &data,
        )
        .len();
        assert!(
            ours < 2 * fdeflate,
            "{ours} bytes against fdeflate's {fdeflate}"
        );
    }

    #[test]
    fn length_symbols_follow_rfc_1951() {
        assert_eq!(length_symbol(3), (257, 0, 0));
        assert_eq!(length_symbol(10), (264, 0, 0));
        assert_eq!(length_symbol(12), (265, 1, 1));
        assert_eq!(length_symbol(130), (280, 15, 4));
        assert_eq!(length_symbol(257), (284, 30, 5));
        assert_eq!(length_symbol(258), (285, 0, 0));
        assert_eq!(run_length(&[3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 4]), 10);
        assert_eq!(run_length(&[3; 16]), 16);
        for len in [31, 32, 33, 63, 64, 65, 100] {
            let mut s = vec![9u8; len];
            s.extend([8, 9, 9]);
            assert_eq!(run_length(&s), len);
            assert_eq!(run_length(&s[..len]), len);
        }
        assert_eq!(run_length(&[1, 2]), 1);
    }
}
