//! Reading GPU images back: texture rows are copied with `bytes_per_row` padded to 256 bytes
//! (`wgpu::COPY_BYTES_PER_ROW_ALIGNMENT`) and unpadded on the CPU; buffers are mapped with a bounded wait.

use super::error::GpuError;
use std::sync::mpsc;
use std::time::Duration;

/// The padded row pitch of a copy of `width` texels of `bytes_per_texel` bytes.
pub const fn padded_bytes_per_row(width: u32, bytes_per_texel: u32) -> u32 {
    let unpadded = width * bytes_per_texel;
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    unpadded.div_ceil(align) * align
}

/// Removes the row padding of `rows` rows of `row_bytes` useful bytes each, `pitch` bytes apart.
pub fn unpad_rows(padded: &[u8], row_bytes: usize, pitch: usize, rows: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(row_bytes * rows);
    for r in 0..rows {
        out.extend_from_slice(&padded[r * pitch..r * pitch + row_bytes]);
    }
    out
}

/// Records the copy of a whole single-layer `width x height` texture into `buffer` with row pitch `pitch`
/// (from [`padded_bytes_per_row`]).
pub fn copy_texture_rows(
    encoder: &mut wgpu::CommandEncoder,
    texture: &wgpu::Texture,
    buffer: &wgpu::Buffer,
    width: u32,
    height: u32,
    pitch: u32,
) {
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(pitch),
                rows_per_image: Some(height),
            },
        },
        wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
    );
}

/// Maps `[0, size)` of each buffer, waits (at most `timeout`) and returns copies of their bytes.
pub fn read_buffers(
    device: &wgpu::Device,
    buffers: &[(&wgpu::Buffer, u64)],
    timeout: Duration,
    adapter: &str,
) -> Result<Vec<Vec<u8>>, GpuError> {
    let (tx, rx) = mpsc::channel();
    for (k, (buffer, size)) in buffers.iter().enumerate() {
        let tx = tx.clone();
        buffer.map_async(wgpu::MapMode::Read, 0..*size, move |r| {
            let _ = tx.send((k, r));
        });
    }
    drop(tx);
    let timed_out = || GpuError::Timeout {
        adapter: adapter.to_string(),
        during: "reading a frame back".into(),
        seconds: timeout.as_secs(),
    };
    match device.poll(wgpu::PollType::Wait {
        submission_index: None,
        timeout: Some(timeout),
    }) {
        Ok(_) => {}
        Err(wgpu::PollError::Timeout) => return Err(timed_out()),
        Err(e) => {
            return Err(GpuError::Device {
                adapter: adapter.to_string(),
                during: "waiting for a frame".into(),
                message: e.to_string(),
            })
        }
    }
    for _ in 0..buffers.len() {
        match rx.recv_timeout(timeout) {
            Ok((_, Ok(()))) => {}
            Ok((_, Err(e))) => {
                return Err(GpuError::Device {
                    adapter: adapter.to_string(),
                    during: "mapping a readback buffer".into(),
                    message: e.to_string(),
                })
            }
            Err(_) => return Err(timed_out()),
        }
    }
    let mut out = Vec::with_capacity(buffers.len());
    for (buffer, size) in buffers {
        let bytes = buffer
            .get_mapped_range(0..*size)
            .map_err(|e| GpuError::Device {
                adapter: adapter.to_string(),
                during: "reading a mapped buffer".into(),
                message: e.to_string(),
            })?
            .to_vec();
        buffer.unmap();
        out.push(bytes);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_padded_to_256_bytes_and_unpadded_back() {
        assert_eq!(padded_bytes_per_row(640, 8), 5120);
        assert_eq!(padded_bytes_per_row(33, 8), 512);
        assert_eq!(padded_bytes_per_row(1, 1), 256);
        let (w, rows, bpt) = (33usize, 3usize, 8usize);
        let pitch = padded_bytes_per_row(w as u32, bpt as u32) as usize;
        let mut padded = vec![0xAAu8; pitch * rows];
        for r in 0..rows {
            for b in 0..w * bpt {
                padded[r * pitch + b] = (r * 7 + b) as u8;
            }
        }
        let out = unpad_rows(&padded, w * bpt, pitch, rows);
        assert_eq!(out.len(), w * bpt * rows);
        for r in 0..rows {
            for b in 0..w * bpt {
                assert_eq!(out[r * w * bpt + b], (r * 7 + b) as u8);
            }
        }
    }
}
