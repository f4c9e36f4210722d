//! The PLY header: format, elements, their scalar and list properties, `comment TextureFile`.

use crate::objects::error::{ObjectError, Result};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Format {
    Ascii,
    BinaryLittle,
    BinaryBig,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    pub(super) fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    pub(super) fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    pub(super) fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Debug, Clone)]
pub(super) enum Property {
    Scalar {
        name: String,
        ty: Scalar,
    },
    List {
        name: String,
        count: Scalar,
        item: Scalar,
    },
}

impl Property {
    pub(super) fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
}

#[derive(Debug, Clone)]
pub(super) struct Element {
    pub(super) name: String,
    pub(super) count: usize,
    pub(super) props: Vec<Property>,
}

pub(super) struct Header {
    pub(super) format: Format,
    pub(super) elements: Vec<Element>,
    pub(super) texture_file: Option<String>,
    /// Byte offset of the body.
    pub(super) body_start: usize,
    /// Number of header lines (the body's first line is this + 1).
    pub(super) lines: usize,
}

pub(super) fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header> {
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut texture_file = None;
    loop {
        let Some(rel_end) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(ObjectError::malformed(
                path,
                "header",
                "no `end_header` line (not a complete PLY file)",
            ));
        };
        line_no += 1;
        let raw = &bytes[pos..pos + rel_end];
        pos += rel_end + 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| {
                ObjectError::malformed(path, format!("line {line_no}"), "header is not text")
            })?
            .trim_end_matches('\r')
            .trim();
        let loc = || format!("line {line_no}");
        if line_no == 1 {
            if line != "ply" {
                return Err(ObjectError::malformed(
                    path,
                    loc(),
                    "not a PLY file (the first line must be `ply`)",
                ));
            }
            continue;
        }
        let mut words = line.split_whitespace();
        match words.next() {
            None => continue,
            Some("format") => {
                let kind = words.next().unwrap_or("");
                format = Some(match kind {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::BinaryLittle,
                    "binary_big_endian" => Format::BinaryBig,
                    other => {
                        return Err(ObjectError::malformed(
                            path,
                            loc(),
                            format!("unknown format `{other}` (expected ascii, binary_little_endian or binary_big_endian)"),
                        ))
                    }
                });
            }
            Some("comment") => {
                let rest: Vec<&str> = words.collect();
                if rest.first() == Some(&"TextureFile") && rest.len() >= 2 {
                    texture_file = Some(rest[1..].join(" "));
                }
            }
            Some("obj_info") => {}
            Some("element") => {
                let name = words.next().ok_or_else(|| {
                    ObjectError::malformed(path, loc(), "`element` needs a name and a count")
                })?;
                let count = words
                    .next()
                    .and_then(|c| c.parse::<usize>().ok())
                    .ok_or_else(|| {
                        ObjectError::malformed(
                            path,
                            loc(),
                            format!("element `{name}` needs a non-negative integer count"),
                        )
                    })?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(ObjectError::malformed(
                        path,
                        loc(),
                        "`property` before any `element`",
                    ));
                };
                let t = words.next().unwrap_or("");
                let prop = if t == "list" {
                    let c = words.next().and_then(Scalar::parse);
                    let i = words.next().and_then(Scalar::parse);
                    let name = words.next();
                    match (c, i, name) {
                        (Some(count), Some(item), Some(name)) if count.is_integer() => {
                            Property::List {
                                name: name.to_string(),
                                count,
                                item,
                            }
                        }
                        _ => {
                            return Err(ObjectError::malformed(
                                path,
                                loc(),
                                "expected `property list <integer type> <type> <name>`",
                            ))
                        }
                    }
                } else {
                    match (Scalar::parse(t), words.next()) {
                        (Some(ty), Some(name)) => Property::Scalar {
                            name: name.to_string(),
                            ty,
                        },
                        _ => {
                            return Err(ObjectError::malformed(
                                path,
                                loc(),
                                format!("expected `property <type> <name>`, got `{line}`"),
                            ))
                        }
                    }
                };
                el.props.push(prop);
            }
            Some("end_header") => break,
            Some(other) => {
                return Err(ObjectError::malformed(
                    path,
                    loc(),
                    format!("unknown header keyword `{other}`"),
                ))
            }
        }
    }
    let format =
        format.ok_or_else(|| ObjectError::malformed(path, "header", "no `format` line"))?;
    Ok(Header {
        format,
        elements,
        texture_file,
        body_start: pos,
        lines: line_no,
    })
}
