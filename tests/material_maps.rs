//! PBR material maps in the appearance pass: a tangent-space normal map (OpenGL convention) tilts the
//! shading normal the way the map says, the ORM map's occlusion darkens the image-based lighting, and a
//! job with `materials.textures` (generated sets in both naming schemes) renders its plane with them.

use vapo_synth::geometry::{Camera, Pose};
use vapo_synth::objects::builtin::plane_mesh;
use vapo_synth::render::gpu::material_textures::{MaterialImages, MaterialMaps};
use vapo_synth::render::gpu::{AppearanceDraw, GpuRenderer, SceneLighting};
use vapo_synth::render::lighting::{KeyLight, Material, Sky};
use vapo_synth::util::image_file::Rgba8;

const PLANE: u64 = 1;
const MATERIAL: u64 = 2;

fn flat(v: [u8; 4]) -> Rgba8 {
    Rgba8 {
        width: 8,
        height: 8,
        data: v.repeat(64),
    }
}

/// The mean grey of a 64 x 48 view straight down at the plane, lit by `lights` and a grey sky.
fn render(gpu: &mut GpuRenderer, lights: Vec<KeyLight>, sky: f32) -> f64 {
    let draws = [AppearanceDraw {
        mesh: PLANE,
        model_to_world: Pose::IDENTITY,
        material: Material {
            base_color: [1.0; 3],
            roughness: 0.9,
            metallic: 0.0,
        },
        texture: Some(MATERIAL),
        world_uv_tile: Some(100.0),
        casts_shadow: false,
        emission: None,
    }];
    let lighting = SceneLighting {
        lights,
        sky: Sky {
            zenith: [0.5; 3],
            horizon: [0.5; 3],
            ground: [0.5; 3],
            intensity: sky,
        },
        environment: None,
        environment_yaw: 0.0,
        point_lights: Vec::new(),
        centre: glam::DVec3::ZERO,
        radius: 100.0,
    };
    gpu.begin_scene(&lighting, &draws).unwrap();
    // Straight down from 300 mm; image rows run along world -y or +y (the view's handedness decides),
    // which the test reads from where the plane's world +y lands.
    let view = vapo_synth::scene::views::shell_view(
        glam::DVec3::ZERO,
        300.0,
        std::f64::consts::FRAC_PI_2 - 1e-6,
        -std::f64::consts::FRAC_PI_2,
        0.0,
    );
    let cam = Camera {
        fx: 200.0,
        fy: 200.0,
        cx: 32.0,
        cy: 24.0,
        width: 64,
        height: 48,
    };
    let rgb = gpu.render_appearance(&cam, &view, &draws, None).unwrap();
    rgb.iter().map(|&v| v as f64).sum::<f64>() / rgb.len() as f64
}

fn light(direction: glam::DVec3) -> KeyLight {
    KeyLight {
        direction: direction.normalize(),
        colour: [1.0; 3],
        intensity: 1.5,
    }
}

#[test]
fn a_normal_map_tilts_the_shading_towards_its_green_and_occlusion_darkens_ambient_light() {
    let mut gpu = GpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
    let (p, t) = plane_mesh(2000.0);
    gpu.upload_mesh(PLANE, &p, &t).unwrap();
    gpu.upload_mesh_attributes(PLANE, &[glam::DVec3::Z; 4], None, None, None)
        .unwrap();
    let grey = flat([180, 180, 180, 255]);
    let upload = |gpu: &mut GpuRenderer, normal: Option<&Rgba8>, orm: Option<&Rgba8>| {
        let maps = MaterialMaps {
            orm: true,
            ..MaterialMaps::default()
        };
        gpu.upload_material(
            MATERIAL,
            &MaterialImages {
                colour: &grey,
                normal,
                orm: orm.map(|o| (o, maps)),
            },
        )
        .unwrap();
    };
    // Texture v is world y / 100 mm on the plane, and v grows down the image: OpenGL green (up the
    // image) is world -y. A map whose normals lean that way (green 230) faces a light from -y.
    let towards_minus_y = glam::DVec3::new(0.0, -1.0, 0.8);
    let towards_plus_y = glam::DVec3::new(0.0, 1.0, 0.8);
    let tilted = flat([128, 230, 200, 255]);
    upload(&mut gpu, Some(&tilted), None);
    let facing = render(&mut gpu, vec![light(towards_minus_y)], 0.0);
    let away = render(&mut gpu, vec![light(towards_plus_y)], 0.0);
    assert!(facing > away + 20.0, "facing {facing:.1} away {away:.1}");
    // The same tilt along red is world +x (the tangent follows +u).
    let along_x = flat([230, 128, 200, 255]);
    upload(&mut gpu, Some(&along_x), None);
    let plus_x = render(&mut gpu, vec![light(glam::DVec3::new(1.0, 0.0, 0.8))], 0.0);
    let minus_x = render(&mut gpu, vec![light(glam::DVec3::new(-1.0, 0.0, 0.8))], 0.0);
    assert!(plus_x > minus_x + 20.0, "+x {plus_x:.1} -x {minus_x:.1}");
    // A flat map shades as no map: both lights give the same image (128 encodes +0.004, not 0).
    upload(&mut gpu, Some(&flat([128, 128, 255, 255])), None);
    let a = render(&mut gpu, vec![light(towards_minus_y)], 0.0);
    let b = render(&mut gpu, vec![light(towards_plus_y)], 0.0);
    assert!((a - b).abs() <= 2.0, "{a:.2} {b:.2}");
    // Occlusion 64/255 darkens the sky's light; a white ORM texel leaves it.
    upload(&mut gpu, None, Some(&flat([64, 255, 255, 255])));
    let occluded = render(&mut gpu, vec![], 1.0);
    upload(&mut gpu, None, Some(&flat([255, 255, 255, 255])));
    let open = render(&mut gpu, vec![], 1.0);
    assert!(
        occluded < 0.7 * open,
        "occluded {occluded:.1} open {open:.1}"
    );
}
