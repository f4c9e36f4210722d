//! The PLY body readers, one per format: ASCII lines of tokens, or binary bytes of either endianness;
//! each names the element, record and line or byte offset of a failure.

use super::header::{Format, Header, Scalar};
use crate::objects::error::{ObjectError, Result};
use std::path::Path;

/// A source of values for the body: ASCII tokens line by line, or binary with an endianness.
pub(super) trait Body {
    /// Starts element record `index` of `element`.
    fn begin(&mut self, element: &str, index: usize) -> Result<()>;
    fn read(&mut self, ty: Scalar) -> Result<f64>;
    /// Ends the record (ASCII: no values may be left on the line).
    fn end(&mut self) -> Result<()>;
    fn finish(&mut self) -> Result<()>;

    /// Reads past a list property's values (a negative count reads none).
    fn skip_list(&mut self, count: Scalar, item: Scalar) -> Result<()> {
        let k = self.read(count)?;
        for _ in 0..(k.max(0.0) as usize) {
            self.read(item)?;
        }
        Ok(())
    }
}

pub(super) struct AsciiBody<'a> {
    pub(super) path: &'a Path,
    pub(super) lines: std::iter::Enumerate<std::str::Lines<'a>>,
    pub(super) first_line: usize,
    pub(super) tokens: Vec<&'a str>,
    pub(super) next: usize,
    pub(super) line_no: usize,
    pub(super) what: String,
}

impl<'a> Body for AsciiBody<'a> {
    fn begin(&mut self, element: &str, index: usize) -> Result<()> {
        self.what = format!("{element} {index}");
        loop {
            match self.lines.next() {
                None => {
                    return Err(ObjectError::malformed(
                        self.path,
                        &self.what,
                        "the file ends before this element (the header's count is larger than the data)",
                    ))
                }
                Some((i, l)) => {
                    self.line_no = self.first_line + i;
                    self.tokens = l.split_whitespace().collect();
                    self.next = 0;
                    if !self.tokens.is_empty() {
                        return Ok(());
                    }
                }
            }
        }
    }

    fn read(&mut self, ty: Scalar) -> Result<f64> {
        let loc = || format!("line {} ({})", self.line_no, self.what);
        let tok = self.tokens.get(self.next).ok_or_else(|| {
            ObjectError::malformed(self.path, loc(), "too few values on this line")
        })?;
        self.next += 1;
        let v: f64 = if ty.is_integer() {
            tok.parse::<i64>().map(|v| v as f64).map_err(|_| {
                ObjectError::malformed(self.path, loc(), format!("`{tok}` is not an integer"))
            })?
        } else {
            let v = if ty == Scalar::F32 {
                tok.parse::<f32>().map(f64::from)
            } else {
                tok.parse::<f64>()
            };
            v.map_err(|_| {
                ObjectError::malformed(self.path, loc(), format!("`{tok}` is not a number"))
            })?
        };
        Ok(v)
    }

    fn end(&mut self) -> Result<()> {
        if self.next != self.tokens.len() {
            return Err(ObjectError::malformed(
                self.path,
                format!("line {} ({})", self.line_no, self.what),
                format!(
                    "{} values on this line, the header declares {}",
                    self.tokens.len(),
                    self.next
                ),
            ));
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        for (i, l) in self.lines.by_ref() {
            if !l.trim().is_empty() {
                return Err(ObjectError::malformed(
                    self.path,
                    format!("line {}", self.first_line + i),
                    "data after the last element (the header's counts are smaller than the data)",
                ));
            }
        }
        Ok(())
    }
}

pub(super) struct BinaryBody<'a> {
    pub(super) path: &'a Path,
    pub(super) bytes: &'a [u8],
    pub(super) pos: usize,
    pub(super) big: bool,
    pub(super) what: String,
}

impl<'a> Body for BinaryBody<'a> {
    fn begin(&mut self, element: &str, index: usize) -> Result<()> {
        self.what = format!("{element} {index}");
        Ok(())
    }

    fn read(&mut self, ty: Scalar) -> Result<f64> {
        let n = ty.size();
        let Some(b) = self.bytes.get(self.pos..self.pos + n) else {
            return Err(ObjectError::malformed(
                self.path,
                &self.what,
                format!(
                    "the file ends at byte {} inside this element (truncated, or the header's counts are too large)",
                    self.bytes.len()
                ),
            ));
        };
        self.pos += n;
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(b);
        if self.big {
            a[..n].reverse();
        }
        Ok(match ty {
            Scalar::I8 => a[0] as i8 as f64,
            Scalar::U8 => a[0] as f64,
            Scalar::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(a),
        })
    }

    fn end(&mut self) -> Result<()> {
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
}

/// The body reader for the header's format: ASCII lines (the body must be text) or binary bytes.
pub(super) fn open_body<'a>(
    path: &'a Path,
    header: &Header,
    body_bytes: &'a [u8],
) -> Result<Box<dyn Body + 'a>> {
    Ok(match header.format {
        Format::Ascii => {
            let text = std::str::from_utf8(body_bytes).map_err(|e| {
                ObjectError::malformed(
                    path,
                    "body",
                    format!(
                        "ASCII body is not text (byte {} after the header)",
                        e.valid_up_to()
                    ),
                )
            })?;
            Box::new(AsciiBody {
                path,
                lines: text.lines().enumerate(),
                first_line: header.lines + 1,
                tokens: Vec::new(),
                next: 0,
                line_no: header.lines,
                what: String::new(),
            })
        }
        Format::BinaryLittle | Format::BinaryBig => Box::new(BinaryBody {
            path,
            bytes: body_bytes,
            pos: 0,
            big: header.format == Format::BinaryBig,
            what: String::new(),
        }),
    })
}
