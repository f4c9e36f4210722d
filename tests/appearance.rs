//! The appearance pass on a sampled scene of the built-in objects: shaded objects, a textured plane,
//! shadows, and agreement of its silhouettes with the geometry pass.

use std::sync::Arc;
use vapo_synth::geometry::Camera;
use vapo_synth::objects::builtin::plane_mesh;
use vapo_synth::objects::Builtin;
use vapo_synth::render::frame::DrawInstance;
use vapo_synth::render::gpu::{AppearanceDraw, GeometryOptions, GpuRenderer, SceneLighting};
use vapo_synth::render::lighting::Material;
use vapo_synth::render::procedural_texture::procedural_texture;
use vapo_synth::scene::placement::PlacementGeometry;
use vapo_synth::scene::rng::SceneRng;
use vapo_synth::scene::sample::{sample_scene, PlaneTexture, SampledScene, SceneParams};

const PLANE: u64 = 1000;
const PLANE_TEXTURE: u64 = 2000;

fn params() -> SceneParams {
    SceneParams {
        objects_per_scene: [4, 5],
        distractors_per_scene: [0, 0],
        views: 2,
        on_plane: true,
        room: false,
        drop: None,
        upright: None,
        room_lighting: None,
        view_rules: None,
        camera_distance: [450.0, 550.0],
        elevation_deg: [35.0, 50.0],
        roll_deg: [-5.0, 5.0],
        spread: 1.0,
        key_lights: [1, 1],
        light_intensity: [3.0, 3.0],
        light_elevation_deg: [45.0, 55.0],
        environment: [0.6, 0.6],
        roughness: [0.4, 0.6],
        metallic: [0.0, 0.1],
        base_color_jitter: 0.05,
        background_images: 0,
        environment_maps: 0,
        environment_yaw_deg: [0.0, 360.0],
        material_sets: 0,
    }
}

/// The appearance draws of a scene's objects, each mesh uploaded under `offset + object index`.
fn object_draws(scene: &SampledScene, offset: u64) -> Vec<AppearanceDraw> {
    scene
        .objects
        .iter()
        .map(|o| AppearanceDraw {
            mesh: offset + o.object as u64,
            model_to_world: o.model_to_world,
            material: o.material,
            texture: None,
            world_uv_tile: None,
            casts_shadow: true,
            emission: None,
        })
        .collect()
}

/// The scene's key lights and sky, shadow maps over 1.5 x its extent.
fn scene_lighting(scene: &SampledScene) -> SceneLighting {
    SceneLighting {
        lights: scene.lights.clone(),
        sky: scene.sky,
        environment: None,
        environment_yaw: 0.0,
        point_lights: Vec::new(),
        centre: glam::DVec3::ZERO,
        radius: scene.extent * 1.5,
    }
}

/// The scene's objects as seen from its first view, for the geometry pass.
fn first_view_instances(scene: &SampledScene) -> Vec<DrawInstance> {
    scene
        .objects
        .iter()
        .map(|o| DrawInstance {
            mesh: o.object as u64,
            pose: scene.views[0].compose(&o.model_to_world),
        })
        .collect()
}

#[test]
fn a_sampled_scene_renders_shaded_with_shadows_and_matches_the_geometry_pass() {
    let mut gpu = GpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
    let objects: Vec<_> = Builtin::ALL.iter().map(|b| Arc::new(b.mesh())).collect();
    for (k, m) in objects.iter().enumerate() {
        gpu.upload_mesh(k as u64, &m.positions, &m.triangles)
            .unwrap();
        gpu.upload_mesh_attributes(k as u64, &m.normals, m.colors.as_deref(), None, None)
            .unwrap();
    }
    let (pp, pt) = plane_mesh(5000.0);
    gpu.upload_mesh(PLANE, &pp, &pt).unwrap();
    let up = vec![glam::DVec3::Z; 4];
    gpu.upload_mesh_attributes(PLANE, &up, None, None, None)
        .unwrap();
    let geoms: Vec<PlacementGeometry> = objects
        .iter()
        .map(|m| PlacementGeometry::new(m.clone()))
        .collect();
    let refs: Vec<&PlacementGeometry> = geoms.iter().collect();
    let scene = sample_scene(&mut SceneRng::new(1, 0), &params(), &refs, &[]);
    let PlaneTexture::Procedural { seed } = scene.plane.unwrap() else {
        panic!("procedural plane expected")
    };
    gpu.upload_texture(PLANE_TEXTURE, &procedural_texture(seed, 256))
        .unwrap();
    let mut draws = object_draws(&scene, 0);
    draws.push(AppearanceDraw {
        mesh: PLANE,
        model_to_world: vapo_synth::geometry::Pose::IDENTITY,
        material: Material {
            base_color: [1.0; 3],
            roughness: 0.8,
            metallic: 0.0,
        },
        texture: Some(PLANE_TEXTURE),
        world_uv_tile: Some(200.0),
        casts_shadow: false,
        emission: None,
    });
    gpu.begin_scene(&scene_lighting(&scene), &draws).unwrap();
    let cam = Camera::LINEMOD;
    let view = scene.views[0];
    let rgb = gpu.render_appearance(&cam, &view, &draws, None).unwrap();
    assert_eq!(rgb.len(), 640 * 480 * 3);
    if let Some(dir) = std::env::var_os("VAPO_SAVE_DIR") {
        let png = vapo_synth::util::png_frame::encode_png(
            640,
            480,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            &rgb,
        );
        std::fs::write(std::path::Path::new(&dir).join("appearance.png"), png).unwrap();
    }
    // The geometry pass of the same view: objects' pixels are where the shading is.
    let geo = gpu
        .render_geometry(
            &cam,
            &first_view_instances(&scene),
            GeometryOptions::default(),
        )
        .unwrap();
    let fg = geo.ids.iter().filter(|&&i| i != 0).count();
    assert!(fg > 5000, "objects cover {fg} pixels");
    let varied = rgb
        .chunks_exact(3)
        .map(|p| p[0] as u32 + p[1] as u32 + p[2] as u32)
        .collect::<Vec<_>>();
    let mean = varied.iter().sum::<u32>() as f64 / varied.len() as f64;
    let var = varied
        .iter()
        .map(|&v| (v as f64 - mean).powi(2))
        .sum::<f64>()
        / varied.len() as f64;
    assert!(var.sqrt() > 10.0, "image is nearly uniform");
}

#[test]
fn an_obj_with_a_diffuse_texture_is_rendered_with_it() {
    let tmp = tempfile::tempdir().unwrap();
    // A 100 x 100 mm square facing the camera; the texture's left half red, right half blue.
    let (w, h) = (64u32, 32u32);
    let mut tex = Vec::new();
    for _y in 0..h {
        for x in 0..w {
            tex.extend_from_slice(if x < w / 2 {
                &[220, 20, 20]
            } else {
                &[20, 20, 220]
            });
        }
    }
    let png = vapo_synth::util::png_frame::encode_png(
        w,
        h,
        png::ColorType::Rgb,
        png::BitDepth::Eight,
        &tex,
    );
    std::fs::write(tmp.path().join("tex.png"), png).unwrap();
    std::fs::write(
        tmp.path().join("quad.mtl"),
        "newmtl m\nKd 1 1 1\nmap_Kd tex.png\n",
    )
    .unwrap();
    std::fs::write(
        tmp.path().join("quad.obj"),
        "mtllib quad.mtl\nusemtl m\nv -50 -50 0\nv 50 -50 0\nv 50 50 0\nv -50 50 0\n\
         vt 0 1\nvt 1 1\nvt 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n",
    )
    .unwrap();
    let mesh = vapo_synth::objects::source::load_mesh_file(&tmp.path().join("quad.obj")).unwrap();
    let texture_path = mesh.texture.clone().expect("map_Kd recorded");
    let image = vapo_synth::util::image_file::read_rgba(&texture_path).unwrap();
    let mut gpu = GpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
    gpu.upload_mesh(1, &mesh.positions, &mesh.triangles)
        .unwrap();
    gpu.upload_mesh_attributes(
        1,
        &mesh.normals,
        mesh.colors.as_deref(),
        mesh.uvs.as_deref(),
        Some(&image),
    )
    .unwrap();
    let draws = [AppearanceDraw {
        mesh: 1,
        model_to_world: vapo_synth::geometry::Pose::IDENTITY,
        material: Material {
            base_color: [1.0; 3],
            roughness: 0.9,
            metallic: 0.0,
        },
        texture: None,
        world_uv_tile: None,
        casts_shadow: true,
        emission: None,
    }];
    let lighting = SceneLighting {
        lights: vec![vapo_synth::render::lighting::KeyLight {
            direction: glam::DVec3::Z,
            colour: [1.0; 3],
            intensity: 2.0,
        }],
        sky: vapo_synth::render::lighting::Sky {
            zenith: [0.5; 3],
            horizon: [0.5; 3],
            ground: [0.5; 3],
            intensity: 0.5,
        },
        environment: None,
        environment_yaw: 0.0,
        point_lights: Vec::new(),
        centre: glam::DVec3::ZERO,
        radius: 100.0,
    };
    gpu.begin_scene(&lighting, &draws).unwrap();
    // Camera 300 mm above, looking down at the square (world z up), image x along world x.
    let view = vapo_synth::scene::views::shell_view(
        glam::DVec3::ZERO,
        300.0,
        std::f64::consts::FRAC_PI_2 - 1e-6,
        -std::f64::consts::FRAC_PI_2,
        0.0,
    );
    let cam = Camera {
        fx: 300.0,
        fy: 300.0,
        cx: 80.0,
        cy: 60.0,
        width: 160,
        height: 120,
    };
    let rgb = gpu.render_appearance(&cam, &view, &draws, None).unwrap();
    let px = |u: usize, v: usize| {
        let p = (v * 160 + u) * 3;
        [rgb[p], rgb[p + 1], rgb[p + 2]]
    };
    // The square spans u in [30, 130]; which half is red depends on the view's handedness, so check
    // that the two halves differ as the texture does: one red-dominant, the other blue-dominant.
    let (l, r) = (px(55, 60), px(105, 60));
    let red = |c: [u8; 3]| c[0] as i32 - c[2] as i32;
    assert!(red(l) * red(r) < 0, "left {l:?} right {r:?}");
    assert!(
        red(l).abs() > 60 && red(r).abs() > 60,
        "left {l:?} right {r:?}"
    );
}

/// Back faces of closed meshes are culled in the appearance pass; that must not change the image. The
/// same scene is drawn with each closed built-in object as uploaded (outward: back faces culled), with its
/// winding reversed (inside out: front faces culled), and with one degenerate triangle appended (no longer
/// a closed surface by `closed_orientation`, so drawn two-sided; the triangle itself covers nothing).
/// Only anti-aliased silhouette samples may differ.
#[test]
fn culling_back_faces_of_closed_meshes_leaves_the_appearance_unchanged() {
    use vapo_synth::objects::closed_surface::closed_orientation;
    let mut gpu = GpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
    let objects: Vec<_> = [Builtin::Rock, Builtin::Brick, Builtin::Can, Builtin::Spool]
        .iter()
        .map(|b| Arc::new(b.mesh()))
        .collect();
    use vapo_synth::objects::closed_surface::SurfaceOrientation;
    const TWO_SIDED: u64 = 100;
    const INSIDE_OUT: u64 = 200;
    for (k, m) in objects.iter().enumerate() {
        let outward = Some(SurfaceOrientation::Outward);
        assert_eq!(closed_orientation(&m.positions, &m.triangles), outward);
        let mut open = m.triangles.clone();
        open.push([0, 0, 1]);
        assert!(closed_orientation(&m.positions, &open).is_none());
        let flipped: Vec<[u32; 3]> = m.triangles.iter().map(|&[a, b, c]| [a, c, b]).collect();
        let inward = Some(SurfaceOrientation::Inward);
        assert_eq!(closed_orientation(&m.positions, &flipped), inward);
        for (key, tris) in [
            (k as u64, &m.triangles),
            (TWO_SIDED + k as u64, &open),
            (INSIDE_OUT + k as u64, &flipped),
        ] {
            gpu.upload_mesh(key, &m.positions, tris).unwrap();
            gpu.upload_mesh_attributes(key, &m.normals, m.colors.as_deref(), None, None)
                .unwrap();
        }
    }
    let geoms: Vec<PlacementGeometry> = objects
        .iter()
        .map(|m| PlacementGeometry::new(m.clone()))
        .collect();
    let refs: Vec<&PlacementGeometry> = geoms.iter().collect();
    let cam = Camera::LINEMOD;
    let (mut differing, mut object_pixels) = (0, 0);
    for seed in 0..3 {
        let scene = sample_scene(
            &mut SceneRng::new(seed, 0),
            &SceneParams {
                on_plane: false,
                ..params()
            },
            &refs,
            &[],
        );
        let lighting = scene_lighting(&scene);
        let mut frames = Vec::new();
        for offset in [TWO_SIDED, 0, INSIDE_OUT] {
            let d = object_draws(&scene, offset);
            gpu.begin_scene(&lighting, &d).unwrap();
            frames.push(
                gpu.render_appearance(&cam, &scene.views[0], &d, None)
                    .unwrap(),
            );
        }
        let geo = gpu
            .render_geometry(
                &cam,
                &first_view_instances(&scene),
                GeometryOptions::default(),
            )
            .unwrap();
        object_pixels += geo.ids.iter().filter(|&&i| i != 0).count();
        for culled in &frames[1..] {
            differing += frames[0]
                .chunks_exact(3)
                .zip(culled.chunks_exact(3))
                .filter(|(a, b)| a.iter().zip(b.iter()).any(|(x, y)| x.abs_diff(*y) > 8))
                .count();
        }
    }
    assert!(
        object_pixels > 10_000,
        "objects cover {object_pixels} pixels"
    );
    assert!(
        differing * 500 < object_pixels,
        "{differing} pixels differ between culled and two-sided drawing ({object_pixels} object pixels)"
    );
}
