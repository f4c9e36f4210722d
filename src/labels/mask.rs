//! A borrowed binary mask (row-major, non-zero = set).

/// A read-only view of a `width x height` mask, row-major, non-zero bytes set.
#[derive(Debug, Clone, Copy)]
pub struct MaskView<'a> {
    pub width: u32,
    pub height: u32,
    pub data: &'a [u8],
}

impl<'a> MaskView<'a> {
    /// A view; `data.len()` must be `width * height`.
    pub fn new(width: u32, height: u32, data: &'a [u8]) -> Option<Self> {
        (data.len() == width as usize * height as usize).then_some(MaskView {
            width,
            height,
            data,
        })
    }

    /// Whether pixel (column `i`, row `j`) is set; pixels outside are unset.
    #[inline]
    pub fn get(&self, i: u32, j: u32) -> bool {
        i < self.width
            && j < self.height
            && self.data[j as usize * self.width as usize + i as usize] != 0
    }
}
