//! Small files the hostile-input and server tests build: tar bundles and PNGs whose header lies.

/// A ustar archive of regular files.
pub fn tar_of(members: &[(&str, &[u8])]) -> Vec<u8> {
    let mut b = tar::Builder::new(Vec::new());
    for (n, d) in members {
        let mut h = tar::Header::new_ustar();
        h.set_size(d.len() as u64);
        h.set_mode(0o644);
        b.append_data(&mut h, n, *d).unwrap();
    }
    b.into_inner().unwrap()
}

/// A `w` x `h` RGB PNG with varied pixels.
pub fn png(w: u32, h: u32) -> Vec<u8> {
    let px: Vec<u8> = (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect();
    vapo_synth::util::png_frame::encode_png(w, h, png::ColorType::Rgb, png::BitDepth::Eight, &px)
}

/// `p` (a PNG) with its IHDR saying `w` x `h`, CRC fixed, so only the declared size is hostile.
pub fn png_declaring(mut p: Vec<u8>, w: u32, h: u32) -> Vec<u8> {
    p[16..20].copy_from_slice(&w.to_be_bytes());
    p[20..24].copy_from_slice(&h.to_be_bytes());
    let crc = crc32fast::hash(&p[12..29]);
    p[29..33].copy_from_slice(&crc.to_be_bytes());
    p
}
