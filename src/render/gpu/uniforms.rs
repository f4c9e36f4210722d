//! The uniform blocks of the shaders as plain-old-data structs: each is `#[repr(C)]` with the field
//! order, types and padding of its WGSL declaration, and a test checks every size and member offset
//! against the struct naga (wgpu's shader compiler) reflects from the shader source.
//!
//! Dynamic-offset draws share [`UNIFORM_STRIDE`]; matrices are column-major `[f32; 16]`.

use bytemuck::{Pod, Zeroable};
use glam::Mat4;

/// Stride of per-draw uniform slots: WebGPU's largest `min_uniform_buffer_offset_alignment`.
pub const UNIFORM_STRIDE: u64 = 256;

/// Shadow-casting directional lights of the appearance pass (`LIGHTS` of `shaders/pbr.wgsl`): an
/// environment map's extracted light and up to two key lights.
pub const LIGHTS: usize = 3;

/// Point lights with cube shadow maps (`POINT_LIGHTS` of `shaders/pbr.wgsl`): a room's ceiling panel
/// and its random point light.
pub const POINT_LIGHTS: usize = 2;

/// `Frame` of `shaders/pbr.wgsl`: the camera, the key lights, the sky's SH and the background.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct FrameUniform {
    pub clip_from_world: [f32; 16],
    pub world_from_clip: [f32; 16],
    pub light_clip_from_world: [[f32; 16]; LIGHTS],
    pub camera_pos: [f32; 4],
    /// xyz: unit direction towards the light; w: 1 when the light is on.
    pub light_dir: [[f32; 4]; LIGHTS],
    /// rgb: colour x intensity.
    pub light_colour: [[f32; 4]; LIGHTS],
    pub sh: [[f32; 4]; 9],
    /// x: sky intensity, y: exposure, z: 1 = background texture instead of the sky, w: shadow texel
    /// size.
    pub params: [f32; 4],
    pub sky_zenith: [f32; 4],
    pub sky_horizon: [f32; 4],
    pub sky_ground: [f32; 4],
    /// x, y: cosine and sine of the environment's yaw about world z; z: 1 = the environment map is
    /// the background; w: the number of its mip levels.
    pub environment: [f32; 4],
    /// xyz: position (world, mm); w: 1 when the light is on.
    pub point_pos: [[f32; 4]; POINT_LIGHTS],
    /// rgb: colour x radiant intensity per mm^2 (irradiance = rgb / d^2, d in mm); w: 1 = emits only
    /// downwards with a Lambertian falloff.
    pub point_colour: [[f32; 4]; POINT_LIGHTS],
    /// Each point light's shadow range (mm): its cube map stores distance / range.
    pub point_far: [f32; 4],
}

/// `Draw` of `shaders/pbr.wgsl`: one instance's transforms and material.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct DrawUniform {
    pub world_from_model: [f32; 16],
    pub normal_from_model: [f32; 16],
    pub base_color: [f32; 4],
    /// x: roughness, y: metallic, z: 1 = sample the texture, w: 1 = uv from world xy / uv scale.
    pub material: [f32; 4],
    /// x: uv scale (mm per texture tile) for planes; y: 1 = normal map; z, w: 1 = roughness and
    /// metallic from the ORM map.
    pub extra: [f32; 4],
    /// rgb: emitted radiance; w: 1 = emissive (drawn unlit, as its radiance).
    pub emission: [f32; 4],
}

/// `ShadowDraw` of `shaders/shadow.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ShadowDrawUniform {
    pub light_clip_from_model: [f32; 16],
}

/// `PointShadowDraw` of `shaders/shadow.wgsl`: one cube face of one point light's shadow map.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct PointShadowDrawUniform {
    pub face_clip_from_model: [f32; 16],
    pub world_from_model: [f32; 16],
    /// xyz: the light's position (world, mm); w: its shadow range (mm).
    pub light: [f32; 4],
}

/// `Draw` of `shaders/geometry.wgsl`: one id/depth or whole-silhouette draw.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GeometryDrawUniform {
    pub clip_from_model: [f32; 16],
    /// Canvas width in pixels (row stride of the bit plane and of the depth plane).
    pub canvas_width: u32,
    /// First word of this instance's silhouette bit plane.
    pub plane_word: u32,
    /// Instance index + 1.
    pub id: u32,
    /// First element of this instance's depth plane, or `u32::MAX` when not asked for.
    pub depth_plane: u32,
}

/// A matrix as the shaders read it.
pub fn mat(m: Mat4) -> [f32; 16] {
    m.to_cols_array()
}

/// The size of a uniform block, for bind group layouts and bindings.
pub const fn size_of<T>() -> u64 {
    std::mem::size_of::<T>() as u64
}

/// Uniform slots of [`UNIFORM_STRIDE`] bytes, one per value (the rest of each slot zero).
pub fn slots<T: Pod>(values: &[T]) -> Vec<u8> {
    let stride = UNIFORM_STRIDE as usize;
    let mut bytes = vec![0u8; values.len().max(1) * stride];
    for (i, v) in values.iter().enumerate() {
        let b = bytemuck::bytes_of(v);
        bytes[i * stride..i * stride + b.len()].copy_from_slice(b);
    }
    bytes
}

/// A Rust struct's members (name, offset) and size, as [`reflect`] gives a WGSL struct's.
#[cfg(test)]
macro_rules! layout {
    ($t:ty { $($f:ident),* $(,)? }) => {
        (
            vec![$((stringify!($f).to_string(), std::mem::offset_of!($t, $f) as u32)),*],
            std::mem::size_of::<$t>() as u32,
        )
    };
}
#[cfg(test)]
pub(crate) use layout;

/// The members (name, offset) and size of struct `name` in a WGSL source, as naga lays it out (the
/// layout tests of the shaders' structs).
#[cfg(test)]
pub(crate) fn reflect(source: &str, name: &str) -> (Vec<(String, u32)>, u32) {
    let module = naga::front::wgsl::parse_str(source).expect("the shader parses");
    for (_, ty) in module.types.iter() {
        if ty.name.as_deref() == Some(name) {
            if let naga::TypeInner::Struct { members, span } = &ty.inner {
                let m = members
                    .iter()
                    .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
                    .collect();
                return (m, *span);
            }
        }
    }
    panic!("no struct {name} in the shader");
}

#[cfg(test)]
mod tests {
    use super::*;

    const PBR: &str = include_str!("../../../shaders/pbr.wgsl");
    const SHADOW: &str = include_str!("../../../shaders/shadow.wgsl");
    const GEOMETRY: &str = include_str!("../../../shaders/geometry.wgsl");

    #[test]
    fn frame_matches_pbr_wgsl() {
        let rust = layout!(FrameUniform {
            clip_from_world,
            world_from_clip,
            light_clip_from_world,
            camera_pos,
            light_dir,
            light_colour,
            sh,
            params,
            sky_zenith,
            sky_horizon,
            sky_ground,
            environment,
            point_pos,
            point_colour,
            point_far,
        });
        assert_eq!(rust, reflect(PBR, "Frame"));
    }

    #[test]
    fn draw_matches_pbr_wgsl() {
        let rust = layout!(DrawUniform {
            world_from_model,
            normal_from_model,
            base_color,
            material,
            extra,
            emission,
        });
        assert_eq!(rust, reflect(PBR, "Draw"));
    }

    #[test]
    fn shadow_draw_matches_shadow_wgsl() {
        let rust = layout!(ShadowDrawUniform {
            light_clip_from_model
        });
        assert_eq!(rust, reflect(SHADOW, "ShadowDraw"));
    }

    #[test]
    fn point_shadow_draw_matches_shadow_wgsl() {
        let rust = layout!(PointShadowDrawUniform {
            face_clip_from_model,
            world_from_model,
            light,
        });
        assert_eq!(rust, reflect(SHADOW, "PointShadowDraw"));
    }

    #[test]
    fn geometry_draw_matches_geometry_wgsl() {
        let rust = layout!(GeometryDrawUniform {
            clip_from_model,
            canvas_width,
            plane_word,
            id,
            depth_plane,
        });
        assert_eq!(rust, reflect(GEOMETRY, "Draw"));
    }

    #[test]
    fn every_draw_block_fits_a_slot_and_slots_keep_values_apart() {
        assert_eq!(size_of::<FrameUniform>() % 16, 0);
        for size in [
            size_of::<DrawUniform>(),
            size_of::<ShadowDrawUniform>(),
            size_of::<PointShadowDrawUniform>(),
            size_of::<GeometryDrawUniform>(),
        ] {
            assert!(size <= UNIFORM_STRIDE && size % 16 == 0, "{size}");
        }
        let a = ShadowDrawUniform {
            light_clip_from_model: [1.0; 16],
        };
        let b = ShadowDrawUniform {
            light_clip_from_model: [2.0; 16],
        };
        let bytes = slots(&[a, b]);
        assert_eq!(bytes.len(), 512);
        assert_eq!(&bytes[..4], &1f32.to_le_bytes());
        assert!(bytes[64..256].iter().all(|&x| x == 0));
        assert_eq!(&bytes[256..260], &2f32.to_le_bytes());
    }
}
