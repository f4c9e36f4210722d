//! Reads the elements of a PLY body into a [`Mesh`]: the vertex layout (positions, normals, colours, uv),
//! faces triangulated as fans, other elements skipped.

use super::body::Body;
use super::header::{Element, Format, Header, Property};
use crate::objects::error::{ObjectError, Result};
use crate::objects::mesh::Mesh;
use crate::util::file_reference::resolve_reference;
use crate::util::read_limits::ReadPolicy;
use glam::DVec3;
use std::path::Path;

/// Where a vertex property goes.
#[derive(Clone, Copy)]
pub(super) enum VertexSlot {
    Pos(usize),
    Normal(usize),
    Color(usize),
    Uv(usize),
    Skip,
}

/// Which optional attributes the first `element vertex` declares, and the property names of its uv pair.
pub(super) struct VertexLayout {
    pub(super) normals: bool,
    pub(super) colors: bool,
    pub(super) uv: bool,
    pub(super) u_name: &'static str,
    pub(super) v_name: &'static str,
}

impl VertexLayout {
    /// The layout of the header's first `element vertex`; an error when there is none or it lacks x, y or z.
    pub(super) fn of(path: &Path, header: &Header) -> Result<VertexLayout> {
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
    pub(super) fn slots(&self, path: &Path, el: &Element) -> Result<Vec<VertexSlot>> {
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
pub(super) struct VertexRecord {
    pub(super) position: [f64; 3],
    pub(super) normal: [f64; 3],
    pub(super) color: [f32; 4],
    pub(super) uv: [f32; 2],
}

/// Reads the body's elements in header order and collects them into a mesh.
pub(super) struct MeshReader<'a> {
    pub(super) path: &'a Path,
    pub(super) body: Box<dyn Body + 'a>,
    pub(super) format: Format,
    pub(super) body_len: usize,
    pub(super) layout: VertexLayout,
    pub(super) mesh: Mesh,
    pub(super) normals: Vec<DVec3>,
    pub(super) colors: Vec<[f32; 4]>,
    pub(super) uvs: Vec<[f32; 2]>,
    pub(super) saw_face: bool,
}

impl<'a> MeshReader<'a> {
    /// Reads every record of `el`: vertices and faces into the mesh, other elements skipped.
    pub(super) fn read_element(&mut self, el: &Element) -> Result<()> {
        match el.name.as_str() {
            "vertex" => self.read_vertices(el),
            "face" => self.read_faces(el),
            _ => self.skip_records(el),
        }
    }

    /// Reads the records of a vertex element: positions, and normals, colours and uvs where declared.
    pub(super) fn read_vertices(&mut self, el: &Element) -> Result<()> {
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
    pub(super) fn read_vertex(
        &mut self,
        el: &Element,
        slots: &[VertexSlot],
    ) -> Result<VertexRecord> {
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
    pub(super) fn read_faces(&mut self, el: &Element) -> Result<()> {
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
    pub(super) fn read_face(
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
    pub(super) fn skip_records(&mut self, el: &Element) -> Result<()> {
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
    pub(super) fn into_mesh(
        self,
        texture_file: Option<String>,
        policy: &ReadPolicy,
    ) -> Result<Mesh> {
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

/// The fewest body bytes one record of `el` can take: binary, its scalars and list counts (a list may be
/// empty); ASCII, one character and a separator per property.
pub(super) fn min_record_bytes(el: &Element, format: Format) -> u64 {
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

/// How many records of `el` to reserve room for: the declared count, but never more than the body's
/// bytes can hold, so a header that declares more than the file has reserves nothing it cannot fill
/// (the reader then stops at the first record past the data, naming it).
pub(super) fn reservation(el: &Element, format: Format, body_len: usize) -> usize {
    el.count
        .min(body_len / min_record_bytes(el, format).max(1) as usize + 1)
}
