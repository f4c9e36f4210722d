//! NumPy `.npy` arrays and `.npz` archives (uncompressed zip), written canonically: fixed timestamps
//! (1980-01-01 00:00), entries in the order given, no extra fields. Loadable with `numpy.load`.
//! The reader accepts stored (uncompressed) archives, zip64 sizes included, as `np.savez` writes them.

use std::collections::BTreeMap;

/// Why bytes are not an `.npy` array this module reads, or an array not of the type asked for.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NpyError {
    #[error("not an .npy array (bad magic)")]
    BadMagic,
    #[error("unsupported .npy version {version}")]
    Version { version: u8 },
    /// The header (or its length field) extends past the end of the bytes.
    #[error("truncated .npy header")]
    TruncatedHeader,
    #[error("header is not text")]
    HeaderNotText,
    /// The header dictionary lacks key `key`.
    #[error("header has no '{key}'")]
    MissingKey { key: &'static str },
    #[error("bad descr")]
    BadDescr,
    #[error("unsupported dtype {descr}")]
    UnsupportedDtype { descr: String },
    #[error("Fortran-ordered arrays are not supported")]
    FortranOrder,
    #[error("bad shape")]
    BadShape,
    #[error("bad shape entry {entry}")]
    BadShapeEntry { entry: String },
    #[error("the shape's size overflows")]
    ShapeOverflow,
    /// Fewer data bytes follow the header than the shape needs.
    #[error("truncated data: expected {expected} bytes")]
    TruncatedData { expected: usize },
    /// An accessor (`to_f32`, ...) of another element type than the array's.
    #[error("dtype is {found:?}, expected {expected:?}")]
    Dtype { found: Dtype, expected: Dtype },
}

/// Why bytes are not an `.npz` archive this module reads.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NpzError {
    #[error("not a zip archive (no end of central directory)")]
    NotZip,
    /// A zip field at byte offset `at` lies past the end of the bytes.
    #[error("truncated zip structure")]
    Truncated { at: usize },
    /// A central directory entry (at byte offset `at`) lacks its signature.
    #[error("corrupt central directory")]
    CorruptCentralDirectory { at: usize },
    #[error(
        "entry {name} is compressed (method {method}); write cards with np.savez, not savez_compressed"
    )]
    Compressed { name: String, method: u16 },
    #[error("entry {name}: bad local header")]
    BadLocalHeader { name: String },
    #[error("entry {name} is truncated")]
    TruncatedEntry { name: String },
    /// Entry `name` is not a valid `.npy` array.
    #[error("entry {name}: {error}")]
    Array { name: String, error: NpyError },
}

/// Element type of an array.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    U8,
    I32,
    I64,
    F32,
    F64,
}

impl Dtype {
    fn descr(self) -> &'static str {
        match self {
            Dtype::U8 => "|u1",
            Dtype::I32 => "<i4",
            Dtype::I64 => "<i8",
            Dtype::F32 => "<f4",
            Dtype::F64 => "<f8",
        }
    }

    fn from_descr(d: &str) -> Option<Dtype> {
        Some(match d {
            "|u1" | "<u1" | "|b1" => Dtype::U8,
            "<i4" => Dtype::I32,
            "<i8" => Dtype::I64,
            "<f4" => Dtype::F32,
            "<f8" => Dtype::F64,
            _ => return None,
        })
    }

    pub fn size(self) -> usize {
        match self {
            Dtype::U8 => 1,
            Dtype::I32 | Dtype::F32 => 4,
            Dtype::I64 | Dtype::F64 => 8,
        }
    }
}

/// An n-dimensional array as little-endian bytes in C order.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub data: Vec<u8>,
}

macro_rules! constructors {
    ($from:ident, $to:ident, $t:ty, $d:expr) => {
        pub fn $from(shape: &[usize], values: &[$t]) -> Array {
            assert_eq!(
                shape.iter().product::<usize>(),
                values.len(),
                "shape and length disagree"
            );
            let mut data = Vec::with_capacity(values.len() * std::mem::size_of::<$t>());
            for v in values {
                data.extend_from_slice(&v.to_le_bytes());
            }
            Array {
                dtype: $d,
                shape: shape.to_vec(),
                data,
            }
        }

        pub fn $to(&self) -> Result<Vec<$t>, NpyError> {
            if self.dtype != $d {
                return Err(NpyError::Dtype {
                    found: self.dtype,
                    expected: $d,
                });
            }
            const N: usize = std::mem::size_of::<$t>();
            Ok(self
                .data
                .chunks_exact(N)
                .map(|c| <$t>::from_le_bytes(c.try_into().expect("chunk of N bytes")))
                .collect())
        }
    };
}

impl Array {
    constructors!(from_u8, to_u8, u8, Dtype::U8);
    constructors!(from_i32, to_i32, i32, Dtype::I32);
    constructors!(from_i64, to_i64, i64, Dtype::I64);
    constructors!(from_f32, to_f32, f32, Dtype::F32);
    constructors!(from_f64, to_f64, f64, Dtype::F64);

    /// The `.npy` (format 1.0) bytes.
    pub fn to_npy(&self) -> Vec<u8> {
        let shape = match self.shape.len() {
            0 => "()".to_string(),
            1 => format!("({},)", self.shape[0]),
            _ => format!(
                "({})",
                self.shape
                    .iter()
                    .map(|s| s.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        let mut header = format!(
            "{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}",
            self.dtype.descr(),
            shape
        );
        // magic(6) + version(2) + len(2) + header + '\n' is a multiple of 64.
        let total = 10 + header.len() + 1;
        header.push_str(&" ".repeat((64 - total % 64) % 64));
        header.push('\n');
        let mut out = Vec::with_capacity(10 + header.len() + self.data.len());
        out.extend_from_slice(b"\x93NUMPY\x01\x00");
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(&self.data);
        out
    }

    /// Parses `.npy` bytes (format 1.x/2.x, C order, the dtypes of [`Dtype`]).
    pub fn from_npy(bytes: &[u8]) -> Result<Array, NpyError> {
        if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
            return Err(NpyError::BadMagic);
        }
        let (hlen, start) = match bytes[6] {
            1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
            2 | 3 => {
                if bytes.len() < 12 {
                    return Err(NpyError::TruncatedHeader);
                }
                (
                    u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
                    12,
                )
            }
            version => return Err(NpyError::Version { version }),
        };
        let header = bytes
            .get(start..start + hlen)
            .ok_or(NpyError::TruncatedHeader)
            .and_then(|h| std::str::from_utf8(h).map_err(|_| NpyError::HeaderNotText))?;
        let field = |key: &'static str| -> Result<&str, NpyError> {
            let i = header
                .find(&format!("'{key}':"))
                .ok_or(NpyError::MissingKey { key })?;
            Ok(header[i + key.len() + 3..].trim_start())
        };
        let descr = field("descr")?;
        let descr = descr
            .strip_prefix('\'')
            .and_then(|d| d.split('\'').next())
            .ok_or(NpyError::BadDescr)?;
        let dtype = Dtype::from_descr(descr).ok_or_else(|| NpyError::UnsupportedDtype {
            descr: descr.to_string(),
        })?;
        if field("fortran_order")?.starts_with("True") {
            return Err(NpyError::FortranOrder);
        }
        let shape_s = field("shape")?;
        let shape_s = shape_s
            .strip_prefix('(')
            .and_then(|s| s.split(')').next())
            .ok_or(NpyError::BadShape)?;
        let shape: Vec<usize> = shape_s
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<usize>().map_err(|_| NpyError::BadShapeEntry {
                    entry: s.to_string(),
                })
            })
            .collect::<Result<_, _>>()?;
        let n = shape
            .iter()
            .try_fold(dtype.size(), |acc, &d| acc.checked_mul(d))
            .ok_or(NpyError::ShapeOverflow)?;
        let data = (start + hlen)
            .checked_add(n)
            .and_then(|end| bytes.get(start + hlen..end))
            .ok_or(NpyError::TruncatedData { expected: n })?
            .to_vec();
        Ok(Array { dtype, shape, data })
    }
}

/// DOS date of 1980-01-01 (day 1, month 1, year 0), time 00:00:00.
const DOS_DATE: u16 = (1 << 5) | 1;
const DOS_TIME: u16 = 0;

/// Writes an `.npz` archive (stored entries `NAME.npy`), in the order given.
pub fn write_npz(entries: &[(&str, &Array)]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut central = Vec::new();
    for (name, arr) in entries {
        let fname = format!("{name}.npy");
        let data = arr.to_npy();
        let crc = crc32fast::hash(&data);
        let offset = out.len() as u32;
        let size = u32::try_from(data.len()).expect("npz entries stay below 4 GiB");
        // Local file header.
        out.extend_from_slice(&0x04034b50u32.to_le_bytes());
        out.extend_from_slice(&20u16.to_le_bytes()); // version needed
        out.extend_from_slice(&0u16.to_le_bytes()); // flags
        out.extend_from_slice(&0u16.to_le_bytes()); // stored
        out.extend_from_slice(&DOS_TIME.to_le_bytes());
        out.extend_from_slice(&DOS_DATE.to_le_bytes());
        out.extend_from_slice(&crc.to_le_bytes());
        out.extend_from_slice(&size.to_le_bytes());
        out.extend_from_slice(&size.to_le_bytes());
        out.extend_from_slice(&(fname.len() as u16).to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        out.extend_from_slice(fname.as_bytes());
        out.extend_from_slice(&data);
        // Central directory entry.
        central.extend_from_slice(&0x02014b50u32.to_le_bytes());
        central.extend_from_slice(&20u16.to_le_bytes()); // made by
        central.extend_from_slice(&20u16.to_le_bytes()); // needed
        central.extend_from_slice(&0u16.to_le_bytes());
        central.extend_from_slice(&0u16.to_le_bytes());
        central.extend_from_slice(&DOS_TIME.to_le_bytes());
        central.extend_from_slice(&DOS_DATE.to_le_bytes());
        central.extend_from_slice(&crc.to_le_bytes());
        central.extend_from_slice(&size.to_le_bytes());
        central.extend_from_slice(&size.to_le_bytes());
        central.extend_from_slice(&(fname.len() as u16).to_le_bytes());
        central.extend_from_slice(&[0u8; 8]); // extra len, comment len, disk, internal attrs
        central.extend_from_slice(&0u32.to_le_bytes()); // external attrs
        central.extend_from_slice(&offset.to_le_bytes());
        central.extend_from_slice(fname.as_bytes());
    }
    let cd_offset = out.len() as u32;
    out.extend_from_slice(&central);
    out.extend_from_slice(&0x06054b50u32.to_le_bytes());
    out.extend_from_slice(&[0u8; 4]);
    out.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    out.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    out.extend_from_slice(&(central.len() as u32).to_le_bytes());
    out.extend_from_slice(&cd_offset.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out
}

fn u16_at(b: &[u8], i: usize) -> Result<u16, NpzError> {
    b.get(i..i + 2)
        .map(|s| u16::from_le_bytes([s[0], s[1]]))
        .ok_or(NpzError::Truncated { at: i })
}

fn u32_at(b: &[u8], i: usize) -> Result<u32, NpzError> {
    b.get(i..i + 4)
        .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
        .ok_or(NpzError::Truncated { at: i })
}

fn u64_at(b: &[u8], i: usize) -> Result<u64, NpzError> {
    b.get(i..i + 8)
        .map(|s| u64::from_le_bytes(s.try_into().expect("8 bytes")))
        .ok_or(NpzError::Truncated { at: i })
}

/// Reads an `.npz` archive into name (without `.npy`) → array.
pub fn read_npz(bytes: &[u8]) -> Result<BTreeMap<String, Array>, NpzError> {
    let eocd = (0..bytes.len().saturating_sub(21))
        .rev()
        .find(|&i| bytes[i..i + 4] == 0x06054b50u32.to_le_bytes())
        .ok_or(NpzError::NotZip)?;
    let count = u16_at(bytes, eocd + 10)? as usize;
    let mut p = u32_at(bytes, eocd + 16)? as usize;
    let mut out = BTreeMap::new();
    for _ in 0..count {
        if u32_at(bytes, p)? != 0x02014b50 {
            return Err(NpzError::CorruptCentralDirectory { at: p });
        }
        let method = u16_at(bytes, p + 10)?;
        let mut csize = u32_at(bytes, p + 20)? as u64;
        let name_len = u16_at(bytes, p + 28)? as usize;
        let extra_len = u16_at(bytes, p + 30)? as usize;
        let comment_len = u16_at(bytes, p + 32)? as usize;
        let mut offset = u32_at(bytes, p + 42)? as u64;
        let name = bytes
            .get(p + 46..p + 46 + name_len)
            .map(|n| String::from_utf8_lossy(n).into_owned())
            .ok_or(NpzError::Truncated { at: p + 46 })?;
        // zip64 extended information: the 0xFFFFFFFF fields in order (usize, csize, offset).
        let mut e = p + 46 + name_len;
        let extra_end = e + extra_len;
        while e + 4 <= extra_end {
            let id = u16_at(bytes, e)?;
            let len = u16_at(bytes, e + 2)? as usize;
            if id == 1 {
                let mut q = e + 4;
                if u32_at(bytes, p + 24)? == u32::MAX {
                    q += 8;
                }
                if csize == u32::MAX as u64 {
                    csize = u64_at(bytes, q)?;
                    q += 8;
                }
                if offset == u32::MAX as u64 {
                    offset = u64_at(bytes, q)?;
                }
            }
            e += 4 + len;
        }
        if method != 0 {
            return Err(NpzError::Compressed { name, method });
        }
        let lo = offset as usize;
        if u32_at(bytes, lo)? != 0x04034b50 {
            return Err(NpzError::BadLocalHeader { name });
        }
        let start = lo + 30 + u16_at(bytes, lo + 26)? as usize + u16_at(bytes, lo + 28)? as usize;
        let data = usize::try_from(csize)
            .ok()
            .and_then(|c| start.checked_add(c))
            .and_then(|end| bytes.get(start..end))
            .ok_or_else(|| NpzError::TruncatedEntry { name: name.clone() })?;
        let arr = Array::from_npy(data).map_err(|error| NpzError::Array {
            name: name.clone(),
            error,
        })?;
        out.insert(name.trim_end_matches(".npy").to_string(), arr);
        p += 46 + name_len + extra_len + comment_len;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_alignment() {
        let a = Array::from_f32(&[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let b = Array::from_i32(&[4], &[-1, 0, 1, 2]);
        let c = Array::from_u8(&[0], &[]);
        let npy = a.to_npy();
        assert_eq!((npy.len() - a.data.len()) % 64, 0);
        let z = write_npz(&[("a", &a), ("b", &b), ("c", &c)]);
        let back = read_npz(&z).unwrap();
        assert_eq!(back["a"], a);
        assert_eq!(back["b"].to_i32().unwrap(), vec![-1, 0, 1, 2]);
        assert_eq!(back["c"].shape, vec![0]);
        // Canonical: the same input gives the same bytes.
        assert_eq!(z, write_npz(&[("a", &a), ("b", &b), ("c", &c)]));
        // Every byte bit-flipped and every truncation: an error or a value, never a panic.
        for i in 0..z.len() {
            for bit in [0x01u8, 0x10, 0x80] {
                let mut m = z.clone();
                m[i] ^= bit;
                let _ = read_npz(&m);
            }
            let _ = read_npz(&z[..i]);
        }
    }
}
