//! PLY reader: ASCII and binary (both endiannesses), BOP property names, vertex colours,
//! `texture_u/texture_v` with `comment TextureFile`. Written for precise errors: every failure names the
//! file and the header line, data line (ASCII) or element index and byte offset (binary).

use super::error::{ObjectError, Result};
use super::mesh::Mesh;
use crate::util::bounded_file::read_regular;
use crate::util::file_reference::resolve_reference;
use crate::util::read_limits::{ReadLimits, ReadPolicy};
use glam::DVec3;
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Ascii,
    BinaryLittle,
    BinaryBig,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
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
    fn parse(s: &str) -> Option<Scalar> {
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

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Debug, Clone)]
enum Property {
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
    fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

struct Header {
    format: Format,
    elements: Vec<Element>,
    texture_file: Option<String>,
    /// Byte offset of the body.
    body_start: usize,
    /// Number of header lines (the body's first line is this + 1).
    lines: usize,
}

fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header> {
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

/// A source of values for the body: ASCII tokens line by line, or binary with an endianness.
trait Body {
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

struct AsciiBody<'a> {
    path: &'a Path,
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    first_line: usize,
    tokens: Vec<&'a str>,
    next: usize,
    line_no: usize,
    what: String,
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

struct BinaryBody<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    pos: usize,
    big: bool,
    what: String,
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

/// Where a vertex property goes.
#[derive(Clone, Copy)]
enum VertexSlot {
    Pos(usize),
    Normal(usize),
    Color(usize),
    Uv(usize),
    Skip,
}

/// Reads a PLY mesh under `policy` (limits, confinement of `comment TextureFile`). Polygons are
/// triangulated as fans; other elements are skipped.
pub fn read_ply(path: &Path, policy: &ReadPolicy) -> Result<Mesh> {
    let bytes = read_regular(path).map_err(|e| ObjectError::io(path, e))?;
    parse_ply(path, &bytes, policy)
}

/// The fewest body bytes one record of `el` can take: binary, its scalars and list counts (a list may be
/// empty); ASCII, one character and a separator per property.
fn min_record_bytes(el: &Element, format: Format) -> u64 {
    match format {
        Format::Ascii => 2 * el.props.len().max(1) as u64,
        Format::BinaryLittle | Format::BinaryBig => el
            .props
            .iter()
            .map(|p| match p {
                Property::Scalar { ty, .. } => ty.size() as u64,
                Property::List { count, .. } => count.size() as u64,
            })
            .sum::<u64>(),
    }
}

/// Checks the header's vertex and face counts against the mesh limits.
fn check_caps(path: &Path, header: &Header, limits: &ReadLimits) -> Result<()> {
    let count = |name: &str| {
        header
            .elements
            .iter()
            .filter(|e| e.name == name)
            .map(|e| e.count as u64)
            .sum::<u64>()
    };
    limits
        .check_mesh(count("vertex"), count("face"))
        .map_err(|e| ObjectError::malformed(path, "header", e.to_string()))
}

/// How many records of `el` to reserve room for: the declared count, but never more than the body's
/// bytes can hold, so a header that declares more than the file has reserves nothing it cannot fill
/// (the reader then stops at the first record past the data, naming it).
fn reservation(el: &Element, format: Format, body_len: usize) -> usize {
    el.count
        .min(body_len / min_record_bytes(el, format).max(1) as usize + 1)
}

/// Parses PLY bytes; `path` names the file in errors and anchors `comment TextureFile`.
pub fn parse_ply(path: &Path, bytes: &[u8], policy: &ReadPolicy) -> Result<Mesh> {
    let header = parse_header(path, bytes)?;
    let body_bytes = &bytes[header.body_start..];
    check_caps(path, &header, &policy.limits)?;
    let body = open_body(path, &header, body_bytes)?;
    let layout = VertexLayout::of(path, &header)?;
    let mut reader = MeshReader {
        path,
        body,
        format: header.format,
        body_len: body_bytes.len(),
        layout,
        mesh: Mesh::default(),
        normals: Vec::new(),
        colors: Vec::new(),
        uvs: Vec::new(),
        saw_face: false,
    };
    for el in &header.elements {
        reader.read_element(el)?;
    }
    reader.body.finish()?;
    reader.into_mesh(header.texture_file, policy)
}

/// The body reader for the header's format: ASCII lines (the body must be text) or binary bytes.
fn open_body<'a>(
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

/// Which optional attributes the first `element vertex` declares, and the property names of its uv pair.
struct VertexLayout {
    normals: bool,
    colors: bool,
    uv: bool,
    u_name: &'static str,
    v_name: &'static str,
}

impl VertexLayout {
    /// The layout of the header's first `element vertex`; an error when there is none or it lacks x, y or z.
    fn of(path: &Path, header: &Header) -> Result<VertexLayout> {
        let vertex_el = header.elements.iter().find(|e| e.name == "vertex");
        let Some(vertex_el) = vertex_el else {
            return Err(ObjectError::malformed(
                path,
                "header",
                "no `element vertex`",
            ));
        };
        let has = |n: &str| vertex_el.props.iter().any(|p| p.name() == n);
        for axis in ["x", "y", "z"] {
            if !has(axis) {
                return Err(ObjectError::malformed(
                    path,
                    "header",
                    format!("element vertex has no property `{axis}`"),
                ));
            }
        }
        let (u_name, v_name) = if has("texture_u") && has("texture_v") {
            ("texture_u", "texture_v")
        } else if has("s") && has("t") {
            ("s", "t")
        } else {
            ("u", "v")
        };
        Ok(VertexLayout {
            normals: has("nx") && has("ny") && has("nz"),
            colors: has("red") && has("green") && has("blue"),
            uv: has(u_name) && has(v_name),
            u_name,
            v_name,
        })
    }

    /// Where each property of vertex element `el` goes; an error when x, y or z is a list.
    fn slots(&self, path: &Path, el: &Element) -> Result<Vec<VertexSlot>> {
        let mut slots = Vec::with_capacity(el.props.len());
        for p in &el.props {
            let slot = match p {
                Property::List { name, .. } => {
                    if ["x", "y", "z"].contains(&name.as_str()) {
                        return Err(ObjectError::malformed(
                            path,
                            "header",
                            format!("vertex property `{name}` must be a scalar"),
                        ));
                    }
                    VertexSlot::Skip
                }
                Property::Scalar { name, .. } => match name.as_str() {
                    "x" => VertexSlot::Pos(0),
                    "y" => VertexSlot::Pos(1),
                    "z" => VertexSlot::Pos(2),
                    "nx" if self.normals => VertexSlot::Normal(0),
                    "ny" if self.normals => VertexSlot::Normal(1),
                    "nz" if self.normals => VertexSlot::Normal(2),
                    "red" if self.colors => VertexSlot::Color(0),
                    "green" if self.colors => VertexSlot::Color(1),
                    "blue" if self.colors => VertexSlot::Color(2),
                    "alpha" if self.colors => VertexSlot::Color(3),
                    n if self.uv && n == self.u_name => VertexSlot::Uv(0),
                    n if self.uv && n == self.v_name => VertexSlot::Uv(1),
                    _ => VertexSlot::Skip,
                },
            };
            slots.push(slot);
        }
        Ok(slots)
    }
}

/// The values of one vertex record (colour white and the rest zero where the file has none).
struct VertexRecord {
    position: [f64; 3],
    normal: [f64; 3],
    color: [f32; 4],
    uv: [f32; 2],
}

/// Reads the body's elements in header order and collects them into a mesh.
struct MeshReader<'a> {
    path: &'a Path,
    body: Box<dyn Body + 'a>,
    format: Format,
    body_len: usize,
    layout: VertexLayout,
    mesh: Mesh,
    normals: Vec<DVec3>,
    colors: Vec<[f32; 4]>,
    uvs: Vec<[f32; 2]>,
    saw_face: bool,
}

impl<'a> MeshReader<'a> {
    /// Reads every record of `el`: vertices and faces into the mesh, other elements skipped.
    fn read_element(&mut self, el: &Element) -> Result<()> {
        match el.name.as_str() {
            "vertex" => self.read_vertices(el),
            "face" => self.read_faces(el),
            _ => self.skip_records(el),
        }
    }

    /// Reads the records of a vertex element: positions, and normals, colours and uvs where declared.
    fn read_vertices(&mut self, el: &Element) -> Result<()> {
        let slots = self.layout.slots(self.path, el)?;
        self.mesh
            .positions
            .reserve(reservation(el, self.format, self.body_len));
        for i in 0..el.count {
            self.body.begin("vertex", i)?;
            let v = self.read_vertex(el, &slots)?;
            self.body.end()?;
            self.mesh.positions.push(DVec3::from_array(v.position));
            if self.layout.normals {
                self.normals.push(DVec3::from_array(v.normal));
            }
            if self.layout.colors {
                self.colors.push(v.color);
            }
            if self.layout.uv {
                self.uvs.push(v.uv);
            }
        }
        Ok(())
    }

    /// Reads the properties of one vertex record into their slots (integer colours scaled from 0..255).
    fn read_vertex(&mut self, el: &Element, slots: &[VertexSlot]) -> Result<VertexRecord> {
        let mut r = VertexRecord {
            position: [0.0; 3],
            normal: [0.0; 3],
            color: [1.0; 4],
            uv: [0.0; 2],
        };
        for (prop, slot) in el.props.iter().zip(slots) {
            match prop {
                Property::Scalar { ty, .. } => {
                    let v = self.body.read(*ty)?;
                    match *slot {
                        VertexSlot::Pos(a) => r.position[a] = v,
                        VertexSlot::Normal(a) => r.normal[a] = v,
                        VertexSlot::Color(a) => {
                            r.color[a] = if ty.is_integer() {
                                (v / 255.0) as f32
                            } else {
                                v as f32
                            }
                        }
                        VertexSlot::Uv(a) => r.uv[a] = v as f32,
                        VertexSlot::Skip => {}
                    }
                }
                Property::List { count, item, .. } => self.body.skip_list(*count, *item)?,
            }
        }
        Ok(r)
    }

    /// Reads the records of a face element, triangulating each polygon as a fan.
    fn read_faces(&mut self, el: &Element) -> Result<()> {
        self.saw_face = true;
        let idx_prop = el
            .props
            .iter()
            .position(|p| {
                matches!(p, Property::List { name, .. } if name == "vertex_indices" || name == "vertex_index")
            })
            .ok_or_else(|| {
                ObjectError::malformed(
                    self.path,
                    "header",
                    "element face has no list property `vertex_indices`",
                )
            })?;
        self.mesh
            .triangles
            .reserve(reservation(el, self.format, self.body_len));
        let mut poly: Vec<u32> = Vec::with_capacity(8);
        for f in 0..el.count {
            self.body.begin("face", f)?;
            self.read_face(el, idx_prop, f, &mut poly)?;
            self.body.end()?;
            if poly.len() < 3 {
                return Err(ObjectError::malformed(
                    self.path,
                    format!("face {f}"),
                    format!(
                        "has {} vertices; a face needs at least 3 to be triangulated",
                        poly.len()
                    ),
                ));
            }
            for j in 1..poly.len() - 1 {
                self.mesh.triangles.push([poly[0], poly[j], poly[j + 1]]);
            }
        }
        Ok(())
    }

    /// Reads the properties of face record `f`, its vertex indices (property `idx_prop`) into `poly`.
    fn read_face(
        &mut self,
        el: &Element,
        idx_prop: usize,
        f: usize,
        poly: &mut Vec<u32>,
    ) -> Result<()> {
        for (pi, prop) in el.props.iter().enumerate() {
            match prop {
                Property::Scalar { ty, .. } => {
                    self.body.read(*ty)?;
                }
                Property::List { count, item, .. } => {
                    let k = self.body.read(*count)?;
                    if k < 0.0 {
                        return Err(ObjectError::malformed(
                            self.path,
                            format!("face {f}"),
                            format!("negative list length {k}"),
                        ));
                    }
                    let k = k as usize;
                    if pi == idx_prop {
                        poly.clear();
                        for _ in 0..k {
                            let v = self.body.read(*item)?;
                            if v < 0.0 || v.fract() != 0.0 || v > u32::MAX as f64 {
                                return Err(ObjectError::malformed(
                                    self.path,
                                    format!("face {f}"),
                                    format!("vertex index {v} is not a valid index"),
                                ));
                            }
                            poly.push(v as u32);
                        }
                    } else {
                        for _ in 0..k {
                            self.body.read(*item)?;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Reads past every record of an element the mesh does not use.
    fn skip_records(&mut self, el: &Element) -> Result<()> {
        for i in 0..el.count {
            self.body.begin(&el.name, i)?;
            for prop in &el.props {
                match prop {
                    Property::Scalar { ty, .. } => {
                        self.body.read(*ty)?;
                    }
                    Property::List { count, item, .. } => self.body.skip_list(*count, *item)?,
                }
            }
            self.body.end()?;
        }
        Ok(())
    }

    /// The finished mesh: refused without faces, optional attributes attached, the texture resolved.
    fn into_mesh(self, texture_file: Option<String>, policy: &ReadPolicy) -> Result<Mesh> {
        let path = self.path;
        if !self.saw_face {
            return Err(ObjectError::unusable(
                path,
                "no `element face`: a point cloud is not a mesh",
            ));
        }
        let mut mesh = self.mesh;
        if self.layout.normals {
            mesh.normals = self.normals;
        }
        if self.layout.colors {
            mesh.colors = Some(self.colors);
        }
        if self.layout.uv {
            mesh.uvs = Some(self.uvs);
        }
        if let Some(tex) = texture_file {
            let file = resolve_reference(path, &tex, policy.confine_references)
                .map_err(|e| ObjectError::malformed(path, "comment TextureFile", e.to_string()))?;
            mesh.texture = Some(file);
        }
        mesh.finish(path)?;
        Ok(mesh)
    }
}

/// Writes a mesh as binary little-endian PLY with BOP's property names (x y z nx ny nz red green blue alpha).
pub fn write_ply_binary(mesh: &Mesh, out: &mut Vec<u8>) {
    let has_colors = mesh.colors.is_some();
    let mut h =
        String::from("ply\nformat binary_little_endian 1.0\ncomment written by vapo-synth\n");
    h.push_str(&format!("element vertex {}\n", mesh.positions.len()));
    h.push_str("property float x\nproperty float y\nproperty float z\n");
    h.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    if has_colors {
        h.push_str(
            "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n",
        );
    }
    h.push_str(&format!("element face {}\n", mesh.triangles.len()));
    h.push_str("property list uchar int vertex_indices\nend_header\n");
    out.extend_from_slice(h.as_bytes());
    for i in 0..mesh.positions.len() {
        for v in mesh.positions[i].to_array() {
            out.extend_from_slice(&(v as f32).to_le_bytes());
        }
        for v in mesh.normals[i].to_array() {
            out.extend_from_slice(&(v as f32).to_le_bytes());
        }
        if let Some(c) = &mesh.colors {
            for v in c[i] {
                out.push((v.clamp(0.0, 1.0) * 255.0).round() as u8);
            }
        }
    }
    for t in &mesh.triangles {
        out.push(3);
        for v in t {
            out.extend_from_slice(&(*v as i32).to_le_bytes());
        }
    }
}
