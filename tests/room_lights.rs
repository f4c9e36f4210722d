//! The room's lights in the appearance pass: a point light's cube shadow map darkens the floor behind a
//! caster (and only there), on every side of the light, and a downward panel light lights what is below
//! it and not what is above; a room-mode job fills the depth image with its floor and walls.

use vapo_synth::geometry::{Camera, Pose};
use vapo_synth::objects::builtin::plane_mesh;
use vapo_synth::objects::Builtin;
use vapo_synth::render::gpu::{AppearanceDraw, GpuRenderer, SceneLighting};
use vapo_synth::render::lighting::{Material, PointLight, Sky};

const PLANE: u64 = 1;
const SPHERE: u64 = 2;

fn draw(mesh: u64, at: glam::DVec3, casts_shadow: bool) -> AppearanceDraw {
    AppearanceDraw {
        mesh,
        model_to_world: Pose::new(glam::DMat3::IDENTITY, at),
        material: Material {
            base_color: [0.8; 3],
            roughness: 0.9,
            metallic: 0.0,
        },
        texture: None,
        world_uv_tile: None,
        casts_shadow,
        emission: None,
    }
}

/// A 96 x 72 view of the floor from above and aside, lit by `light` only; grey per pixel.
fn render(
    gpu: &mut GpuRenderer,
    light: PointLight,
    sphere_at: glam::DVec3,
    casts: bool,
) -> Vec<f64> {
    let draws = [
        draw(PLANE, glam::DVec3::ZERO, false),
        draw(SPHERE, sphere_at, casts),
    ];
    let lighting = SceneLighting {
        lights: vec![],
        sky: Sky {
            zenith: [0.0; 3],
            horizon: [0.0; 3],
            ground: [0.0; 3],
            intensity: 0.0,
        },
        environment: None,
        environment_yaw: 0.0,
        point_lights: vec![light],
        centre: glam::DVec3::ZERO,
        radius: 300.0,
    };
    gpu.begin_scene(&lighting, &draws).unwrap();
    let view = vapo_synth::scene::views::shell_view(glam::DVec3::ZERO, 1300.0, 1.2, 0.3, 0.0);
    let cam = Camera {
        fx: 120.0,
        fy: 120.0,
        cx: 48.0,
        cy: 36.0,
        width: 96,
        height: 72,
    };
    let rgb = gpu.render_appearance(&cam, &view, &draws, None).unwrap();
    rgb.chunks_exact(3)
        .map(|p| p.iter().map(|&v| v as f64).sum::<f64>() / 3.0)
        .collect()
}

/// A renderer with the floor (6 m square) and the built-in sphere uploaded.
fn plane_and_sphere() -> GpuRenderer {
    let mut gpu = GpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
    let (p, t) = plane_mesh(3000.0);
    gpu.upload_mesh(PLANE, &p, &t).unwrap();
    gpu.upload_mesh_attributes(PLANE, &[glam::DVec3::Z; 4], None, None, None)
        .unwrap();
    let sphere = Builtin::Sphere.mesh();
    gpu.upload_mesh(SPHERE, &sphere.positions, &sphere.triangles)
        .unwrap();
    gpu.upload_mesh_attributes(SPHERE, &sphere.normals, None, None, None)
        .unwrap();
    gpu
}

#[test]
fn a_point_lights_cube_map_shadows_the_floor_behind_a_caster_on_every_side() {
    let mut gpu = plane_and_sphere();
    let light = |at: glam::DVec3| PointLight {
        position: at,
        colour: [1.0; 3],
        intensity: 1.5,
        downward: false,
    };
    // The light beside the caster on each of the cube's side faces and above it: the floor behind
    // the sphere darkens only when the sphere casts shadows.
    for (light_at, sphere_at) in [
        (
            glam::DVec3::new(0.0, 0.0, 600.0),
            glam::DVec3::new(0.0, 0.0, 250.0),
        ),
        (
            glam::DVec3::new(-500.0, 0.0, 300.0),
            glam::DVec3::new(-300.0, 0.0, 200.0),
        ),
        (
            glam::DVec3::new(500.0, 0.0, 300.0),
            glam::DVec3::new(300.0, 0.0, 200.0),
        ),
        (
            glam::DVec3::new(0.0, -500.0, 300.0),
            glam::DVec3::new(0.0, -300.0, 200.0),
        ),
        (
            glam::DVec3::new(0.0, 500.0, 300.0),
            glam::DVec3::new(0.0, 300.0, 200.0),
        ),
    ] {
        let lit = render(&mut gpu, light(light_at), sphere_at, false);
        let shadowed = render(&mut gpu, light(light_at), sphere_at, true);
        let darker = lit
            .iter()
            .zip(&shadowed)
            .filter(|(a, b)| **a - **b > 15.0)
            .count();
        let brighter = lit
            .iter()
            .zip(&shadowed)
            .filter(|(a, b)| **b - **a > 2.0)
            .count();
        assert!(darker > 40, "light {light_at}: {darker} pixels in shadow");
        assert_eq!(brighter, 0, "light {light_at}: a shadow never brightens");
    }
}

#[test]
fn a_downward_panel_lights_the_floor_below_it_and_nothing_above() {
    let mut gpu = plane_and_sphere();
    let panel = |z: f64| PointLight {
        position: glam::DVec3::new(0.0, 0.0, z),
        colour: [1.0; 3],
        intensity: 1.5,
        downward: true,
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    // Above the floor it lights it; below the floor (facing down) it lights nothing there.
    let above = render(
        &mut gpu,
        panel(800.0),
        glam::DVec3::new(2000.0, 2000.0, 5000.0),
        false,
    );
    let below = render(
        &mut gpu,
        panel(-10.0),
        glam::DVec3::new(2000.0, 2000.0, 5000.0),
        false,
    );
    assert!(mean(&above) > 20.0, "{}", mean(&above));
    assert!(mean(&below) < 1.0, "{}", mean(&below));
}
