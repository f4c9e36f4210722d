//! The wgpu geometry renderer against the independent CPU references (ray-cast buffers, analytic pixel
//! sets). Needs an adapter: a GPU, or lavapipe (`apt-get install -y mesa-vulkan-drivers libvulkan1`).

mod common;

use common::{random_pose, rng, square, test_data};
use glam::{DMat3, DVec3};
use vapo_synth::geometry::{Camera, Pose};
use vapo_synth::objects::source::load_mesh_file;
use vapo_synth::objects::{Builtin, Mesh};
use vapo_synth::raytrace::reference_buffers::{reference_frame, PosedBvh};
use vapo_synth::raytrace::MeshBvh;
use vapo_synth::render::frame::DrawInstance;
use vapo_synth::render::gpu::{GeometryOptions, GpuRenderer};

fn renderer() -> GpuRenderer {
    match GpuRenderer::new() {
        Ok(r) => {
            eprintln!("adapter: {}", r.adapter());
            r
        }
        Err(e) => panic!("{e}"),
    }
}

fn small_camera() -> Camera {
    Camera {
        fx: 100.0,
        fy: 100.0,
        cx: 32.0,
        cy: 24.0,
        width: 64,
        height: 48,
    }
}

fn at_z(z: f64) -> Pose {
    Pose::new(DMat3::IDENTITY, DVec3::new(0.0, 0.0, z))
}

#[test]
fn fronto_parallel_square_id_buffer_is_the_analytic_pixel_set() {
    let mut gpu = renderer();
    let cam = small_camera();
    // [-10.2, 9.7] x [-7.3, 10.1] at Z = 100 projects to [21.8, 41.7] x [16.7, 34.1].
    let (pos, tris) = square(-10.2, 9.7, -7.3, 10.1);
    gpu.upload_mesh(7, &pos, &tris).unwrap();
    let f = gpu
        .render_geometry(
            &cam,
            &[DrawInstance {
                mesh: 7,
                pose: at_z(100.0),
            }],
            GeometryOptions::default(),
        )
        .unwrap();
    let mut count = 0;
    for j in 0..48u32 {
        for i in 0..64u32 {
            let (u, v) = (i as f64 + 0.5, j as f64 + 0.5);
            let inside = (21.8..=41.7).contains(&u) && (16.7..=34.1).contains(&v);
            let k = (j * 64 + i) as usize;
            assert_eq!(f.ids[k] == 1, inside, "pixel ({i}, {j})");
            assert_eq!(f.masks[0].get(i, j), inside, "mask pixel ({i}, {j})");
            if inside {
                assert!((f.depth[k] - 100.0).abs() < 1e-4, "{}", f.depth[k]);
                count += 1;
            } else {
                assert_eq!(f.depth[k], 0.0);
            }
        }
    }
    assert_eq!(count, 20 * 17);
    assert_eq!(f.full[0].px_count, 20 * 17);
    let b = f.full[0].bbox.unwrap();
    assert_eq!([b.x_min, b.y_min, b.x_max, b.y_max], [22, 17, 41, 33]);
}

#[test]
fn whole_silhouettes_leaving_the_image_are_counted_on_the_3x_canvas() {
    let mut gpu = renderer();
    let cam = small_camera();
    // u in [32 + 10 (x0), 32 + 10 (x1)] for x at Z = 100 (fx = 100 => u = 32 + x).
    // Square A: x in [-50.2, -20.0] (u in [-18.2, 12.0]), y in [-5.0, 5.0] (v in [19, 29]): leaves left.
    let (pa, ta) = square(-50.2, -20.0, -5.0, 5.0);
    // Square B: entirely right of the image, u in [70.3, 90.0] (inside the 3x canvas [-64, 128)).
    let (pb, tb) = square(38.3, 58.0, -5.0, 5.0);
    // Square C: larger than the whole 3x canvas horizontally: u in [-100, 200] -> clipped to [-64, 128).
    let (pc, tc) = square(-132.0, 168.0, 10.0, 12.0);
    gpu.upload_mesh(1, &pa, &ta).unwrap();
    gpu.upload_mesh(2, &pb, &tb).unwrap();
    gpu.upload_mesh(3, &pc, &tc).unwrap();
    let inst = |mesh| DrawInstance {
        mesh,
        pose: at_z(100.0),
    };
    let f = gpu
        .render_geometry(
            &cam,
            &[inst(1), inst(2), inst(3)],
            GeometryOptions::default(),
        )
        .unwrap();
    // Pixel centres i + 0.5 in [-18.2, 12.0] -> i in -18..=11 (30 columns); v in [19, 29] -> j in 19..=28.
    assert_eq!(f.full[0].px_count, 30 * 10);
    let b = f.full[0].bbox.unwrap();
    assert_eq!([b.x_min, b.y_min, b.x_max, b.y_max], [-18, 19, 11, 28]);
    assert_eq!(f.masks[0].count(), 12 * 10);
    // B: i + 0.5 in [70.3, 90.0] -> i in 70..=89.
    assert_eq!(f.full[1].px_count, 20 * 10);
    assert_eq!(f.full[1].bbox.unwrap().x_min, 70);
    assert_eq!(f.masks[1].count(), 0);
    // C: v in [34, 36] -> j in 34..=35; columns -64..=127 of the 3x canvas (192).
    assert_eq!(f.full[2].px_count, 192 * 2);
    let c = f.full[2].bbox.unwrap();
    assert_eq!([c.x_min, c.x_max], [-64, 127]);
}

/// Distance (pixels) from image point `q` to the projection of a camera-frame triangle (0 inside), and
/// the Z where the ray through `q` meets the triangle's plane.
fn projected_distance_and_plane_z(cam: &Camera, tri: [DVec3; 3], q: glam::DVec2) -> (f64, f64) {
    let p: Vec<glam::DVec2> = tri.iter().map(|x| cam.project(*x)).collect();
    let seg = |a: glam::DVec2, b: glam::DVec2| {
        let ab = b - a;
        let t = ((q - a).dot(ab) / ab.length_squared().max(1e-30)).clamp(0.0, 1.0);
        (a + t * ab - q).length()
    };
    let s = |a: glam::DVec2, b: glam::DVec2| (b - a).perp_dot(q - a);
    let (s0, s1, s2) = (s(p[0], p[1]), s(p[1], p[2]), s(p[2], p[0]));
    let inside = (s0 >= 0.0 && s1 >= 0.0 && s2 >= 0.0) || (s0 <= 0.0 && s1 <= 0.0 && s2 <= 0.0);
    let dist = if inside {
        0.0
    } else {
        seg(p[0], p[1]).min(seg(p[1], p[2])).min(seg(p[2], p[0]))
    };
    let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
    let d = DVec3::new((q.x - cam.cx) / cam.fx, (q.y - cam.cy) / cam.fy, 1.0);
    (dist, n.dot(tri[0]) / n.dot(d))
}

/// Whether the renderer's depth at pixel (i, j) is that of a triangle of `mesh` whose projection passes
/// within `tol` pixels of the pixel centre: a coverage difference below the rasteriser's sub-pixel
/// precision (vertices snap to a fixed-point grid, 1/256 pixel on lavapipe), not a wrong surface.
fn explained_by_subpixel_snapping(
    cam: &Camera,
    mesh: &Mesh,
    pose: &Pose,
    i: u32,
    j: u32,
    z: f64,
    tol: f64,
) -> bool {
    let q = glam::DVec2::new(i as f64 + 0.5, j as f64 + 0.5);
    mesh.triangles.iter().any(|t| {
        let tri = t.map(|v| pose.apply(mesh.positions[v as usize]));
        if tri.iter().any(|x| x.z <= 1.0) {
            return false;
        }
        let (dist, plane_z) = projected_distance_and_plane_z(cam, tri, q);
        dist <= tol && (plane_z - z).abs() <= 0.5
    })
}

/// The ray-cast reference and the renderer on one posed scene: (agreeing pixels, union of foregrounds,
/// worst depth difference where both see the same instance, pixels whose depth differs by more than
/// 0.5 mm only because of sub-pixel snapping).
fn compare_with_reference(
    gpu: &mut GpuRenderer,
    cam: &Camera,
    meshes: &[Mesh],
    bvhs: &[MeshBvh],
    poses: &[Pose],
) -> (usize, usize, f64, usize) {
    let scene: Vec<PosedBvh> = bvhs
        .iter()
        .zip(poses)
        .map(|(b, p)| PosedBvh { bvh: b, pose: *p })
        .collect();
    let reference = reference_frame(cam, &scene);
    let instances: Vec<DrawInstance> = (0..meshes.len())
        .map(|k| DrawInstance {
            mesh: k as u64,
            pose: poses[k],
        })
        .collect();
    let f = gpu
        .render_geometry(cam, &instances, GeometryOptions::default())
        .unwrap();
    let (mut agree, mut union, mut worst, mut snapped) = (0, 0, 0f64, 0);
    for (p, (&a, &b)) in f.ids.iter().zip(&reference.ids).enumerate() {
        if a == 0 && b == 0 {
            continue;
        }
        union += 1;
        if a != b {
            continue;
        }
        agree += 1;
        let d = (f.depth[p] - reference.depth[p]).abs() as f64;
        if d <= 0.5 {
            worst = worst.max(d);
            continue;
        }
        let (i, j) = ((p as u32) % cam.width, (p as u32) / cam.width);
        let k = a as usize - 1;
        assert!(
            explained_by_subpixel_snapping(cam, &meshes[k], &poses[k], i, j, f.depth[p] as f64, 0.01),
            "pixel ({i}, {j}): renderer depth {} vs ray cast {} is no surface of instance {k} near the pixel centre",
            f.depth[p],
            reference.depth[p]
        );
        snapped += 1;
    }
    (agree, union, worst, snapped)
}

/// Linemod models 1, 5, 6, 8 and 9 when the test data is there, else the built-ins `fallback`.
fn linemod_or(test: &str, fallback: &[Builtin]) -> Vec<Mesh> {
    match test_data(test) {
        Some(d) => [1u32, 5, 6, 8, 9]
            .iter()
            .map(|id| load_mesh_file(&d.join(format!("lm/models/obj_{id:06}.ply"))).unwrap())
            .collect(),
        None => fallback.iter().map(|b| b.mesh()).collect(),
    }
}

/// Uploads `meshes` under their indices and returns their BVHs (the ray-cast reference's input).
fn upload_with_bvhs(gpu: &mut GpuRenderer, meshes: &[Mesh]) -> Vec<MeshBvh> {
    for (k, m) in meshes.iter().enumerate() {
        gpu.upload_mesh(k as u64, &m.positions, &m.triangles)
            .unwrap();
    }
    meshes
        .iter()
        .map(|m| MeshBvh::new(&m.positions, &m.triangles))
        .collect()
}

#[test]
fn posed_meshes_agree_with_the_ray_cast_reference() {
    // Five real Linemod models at 640x480 when the data is there; the built-in objects otherwise.
    let meshes = linemod_or(
        "GPU vs reference on Linemod",
        &[
            Builtin::Mug,
            Builtin::Can,
            Builtin::Brick,
            Builtin::Rock,
            Builtin::Spool,
        ],
    );
    let cam = Camera::LINEMOD;
    let mut gpu = renderer();
    let bvhs = upload_with_bvhs(&mut gpu, &meshes);
    let mut r = rng(41);
    let (mut agree, mut union, mut worst, mut snapped) = (0, 0, 0f64, 0);
    for frame in 0..4 {
        let poses: Vec<Pose> = meshes
            .iter()
            .enumerate()
            .map(|(k, m)| {
                let (lo, hi) = m.bbox();
                let mut p = random_pose(&mut r, 0.5 * (lo + hi), 600.0);
                p.t.x += (k as f64 - 2.0) * 70.0; // overlapping neighbours
                p
            })
            .collect();
        let (a, u, w, s) = compare_with_reference(&mut gpu, &cam, &meshes, &bvhs, &poses);
        eprintln!(
            "frame {frame}: {a}/{u} = {:.4}% agree, worst depth {w:.5} mm, {s} pixels on a sub-pixel crack",
            100.0 * a as f64 / u as f64
        );
        agree += a;
        union += u;
        worst = worst.max(w);
        snapped += s;
    }
    assert!(union > 40_000, "scene too small: {union} pixels");
    let share = agree as f64 / union as f64;
    assert!(share >= 0.995, "id buffers agree on {:.4}%", 100.0 * share);
    assert!(worst <= 0.5, "depth differs by {worst} mm");
    // Where depth differs by more, the renderer drew a surface whose edge passes within 0.01 px of the
    // pixel centre (checked above for each such pixel); those must stay rare.
    assert!(
        snapped * 10_000 <= union,
        "{snapped} snapped pixels of {union}"
    );
}

#[test]
fn instance_depth_equals_each_instance_drawn_alone_and_masks_its_silhouette() {
    let mut gpu = renderer();
    let meshes = [Builtin::Mug.mesh(), Builtin::Can.mesh()];
    for (k, m) in meshes.iter().enumerate() {
        gpu.upload_mesh(k as u64, &m.positions, &m.triangles)
            .unwrap();
    }
    let cam = Camera {
        width: 160,
        height: 120,
        fx: 200.0,
        fy: 200.0,
        cx: 80.0,
        cy: 60.0,
    };
    let mut r = rng(5);
    let instances: Vec<DrawInstance> = meshes
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let (lo, hi) = m.bbox();
            let mut pose = random_pose(&mut r, 0.5 * (lo + hi), 500.0);
            pose.t.x = pose.t.x * 0.2 + k as f64 * 30.0;
            pose.t.y *= 0.2;
            DrawInstance {
                mesh: k as u64,
                pose,
            }
        })
        .collect();
    let together = gpu
        .render_geometry(
            &cam,
            &instances,
            GeometryOptions {
                instance_depth: true,
                ..Default::default()
            },
        )
        .unwrap();
    let depths = together.instance_depth.as_ref().unwrap();
    let mut occluded = 0;
    for (k, inst) in instances.iter().enumerate() {
        let alone = gpu
            .render_geometry(&cam, &[*inst], GeometryOptions::default())
            .unwrap();
        assert_eq!(alone.masks[0], together.masks[k], "silhouette {k}");
        for (p, (&d_alone, &d_together)) in alone.depth.iter().zip(&depths[k]).enumerate() {
            assert_eq!(d_alone, d_together, "instance {k} pixel {p}");
            if alone.ids[p] != 0 && together.ids[p] != k as u32 + 1 {
                occluded += 1;
            }
            let (i, j) = ((p % 160) as u32, (p / 160) as u32);
            assert_eq!(together.masks[k].get(i, j), alone.ids[p] != 0);
        }
    }
    assert!(occluded > 50, "the scene should have overlaps ({occluded})");
}

#[test]
fn bad_requests_are_errors_not_panics() {
    let mut gpu = renderer();
    let cam = small_camera();
    let missing = gpu.render_geometry(
        &cam,
        &[DrawInstance {
            mesh: 99,
            pose: at_z(100.0),
        }],
        GeometryOptions::default(),
    );
    assert!(missing.unwrap_err().to_string().contains("not uploaded"));
    let (pos, _) = square(0.0, 1.0, 0.0, 1.0);
    let bad = gpu.upload_mesh(1, &pos, &[[0, 1, 9]]);
    assert!(bad.unwrap_err().to_string().contains("out of range"));
    let huge = Camera {
        width: 1_000_000,
        ..cam
    };
    assert!(gpu
        .render_geometry(&huge, &[], GeometryOptions::default())
        .is_err());
    // More silhouette planes / per-instance depth than a buffer may hold: refused before allocating.
    let (pos, tris) = square(-1.0, 1.0, -1.0, 1.0);
    gpu.upload_mesh(2, &pos, &tris).unwrap();
    let big = Camera {
        width: 4096,
        height: 4096,
        ..cam
    };
    let many = vec![
        DrawInstance {
            mesh: 2,
            pose: at_z(100.0),
        };
        1000
    ];
    let e = gpu
        .render_geometry(
            &big,
            &many,
            GeometryOptions {
                instance_depth: true,
                ..Default::default()
            },
        )
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bytes of") && e.contains("fewer instances"),
        "{e}"
    );
    // The renderer is still usable afterwards.
    let f = gpu
        .render_geometry(&cam, &many[..1], GeometryOptions::default())
        .unwrap();
    assert!(f.masks[0].count() > 0);
}

#[test]
fn the_ground_plane_depth_computed_on_the_cpu_equals_the_rendered_plane() {
    let mut gpu = renderer();
    let (pos, tris) = vapo_synth::objects::builtin::plane_mesh(2000.0);
    gpu.upload_mesh(1, &pos, &tris).unwrap();
    let cam = Camera {
        fx: 200.0,
        fy: 200.0,
        cx: 80.0,
        cy: 60.0,
        width: 160,
        height: 120,
    };
    let view =
        vapo_synth::scene::views::shell_view(DVec3::new(10.0, -20.0, 0.0), 600.0, 0.35, 0.7, 0.2);
    let f = gpu
        .render_geometry(
            &cam,
            &[DrawInstance {
                mesh: 1,
                pose: view,
            }],
            GeometryOptions::default(),
        )
        .unwrap();
    let n = (cam.width * cam.height) as usize;
    let mut cpu = vec![0.0f32; n];
    cam.ground_plane_depth_where(&view, 2000.0, &vec![0; n], &vec![0.0; n], &mut cpu);
    let (mut both, mut differ) = (0, 0);
    for (g, c) in f.depth.iter().zip(&cpu) {
        if (*g > 0.0) != (*c > 0.0) {
            differ += 1;
        } else if *g > 0.0 {
            both += 1;
            assert!(((g - c) / c).abs() < 1e-4, "{g} vs {c}");
        }
    }
    assert!(both > 5000, "{both}");
    // Only pixel centres on the plane's far edge may fall on different sides.
    assert!(differ * 200 <= both, "{differ} of {both}");
}

/// The geometry pass culls the back faces of closed meshes seen from outside; that must leave every
/// buffer of the frame bit for bit as drawing both sides gives it. Each closed built-in object is
/// uploaded as is (outward: back faces culled) and inside out (its triangles' vertex order reversed:
/// front faces culled), and each of those again with a degenerate triangle appended (no longer a closed
/// surface, so drawn two-sided; the triangle covers nothing) as the reference. The scenes have
/// overlaps, instances leaving the image (their whole silhouettes on the larger canvas), a reflected pose
/// (which swaps front and back on screen) and, in a frame of its own, a camera inside an object (its
/// box crosses the near plane, so it is drawn two-sided: culled, its inside would vanish).
#[test]
fn culling_back_faces_of_closed_meshes_leaves_the_geometry_frame_unchanged() {
    use vapo_synth::objects::closed_surface::{closed_orientation, SurfaceOrientation};
    let mut gpu = renderer();
    let objects = [Builtin::Rock, Builtin::Brick, Builtin::Can, Builtin::Spool].map(|b| b.mesh());
    // Mesh keys: object + OUTWARD or INSIDE_OUT, + TWO_SIDED for the reference.
    const OUTWARD: u64 = 0;
    const INSIDE_OUT: u64 = 100;
    const TWO_SIDED: u64 = 1000;
    for (k, m) in objects.iter().enumerate() {
        let flipped: Vec<[u32; 3]> = m.triangles.iter().map(|&[a, b, c]| [a, c, b]).collect();
        for (winding, tris, facing) in [
            (OUTWARD, m.triangles.clone(), SurfaceOrientation::Outward),
            (INSIDE_OUT, flipped, SurfaceOrientation::Inward),
        ] {
            let mut open = tris.clone();
            open.push([0, 0, 1]);
            assert_eq!(closed_orientation(&m.positions, &tris), Some(facing));
            assert_eq!(closed_orientation(&m.positions, &open), None);
            let key = k as u64 + winding;
            gpu.upload_mesh(key, &m.positions, &tris).unwrap();
            gpu.upload_mesh(key + TWO_SIDED, &m.positions, &open)
                .unwrap();
        }
    }
    let cam = Camera::LINEMOD;
    let options = GeometryOptions {
        instance_depth: true,
        annotated: None,
    };
    let mut r = rng(17);
    let (mut covered, mut leaving, mut reflected) = (0, 0, 0);
    let (mut depth_differs, mut depth_compared) = (0, 0);
    for scene in 0..6 {
        let instances: Vec<DrawInstance> = if scene == 5 {
            // The camera at the centre of a rock.
            let (lo, hi) = objects[0].bbox();
            vec![DrawInstance {
                mesh: 0,
                pose: Pose::new(DMat3::IDENTITY, -0.5 * (lo + hi)),
            }]
        } else {
            (0..6)
                .map(|n| {
                    let k = (n + scene) % objects.len();
                    let (lo, hi) = objects[k].bbox();
                    let mut pose = random_pose(&mut r, 0.5 * (lo + hi), 400.0);
                    if n == 4 {
                        pose.t.x += 0.45 * pose.t.z;
                        leaving += 1;
                    }
                    if n == 5 {
                        pose.r *= DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0));
                        reflected += 1;
                    }
                    DrawInstance {
                        mesh: k as u64,
                        pose,
                    }
                })
                .collect()
        };
        let mut with = |offset: u64| {
            let shifted: Vec<DrawInstance> = instances
                .iter()
                .map(|d| DrawInstance {
                    mesh: d.mesh + offset,
                    pose: d.pose,
                })
                .collect();
            gpu.render_geometry(&cam, &shifted, options).unwrap()
        };
        // Pixels whose values differ (bit for bit), and the largest difference.
        let differ = |a: &[f32], b: &[f32]| {
            let n = a
                .iter()
                .zip(b)
                .filter(|(x, y)| x.to_bits() != y.to_bits())
                .count();
            let worst = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            (n, worst)
        };
        for (what, winding) in [("outward", OUTWARD), ("inside out", INSIDE_OUT)] {
            let (both, culled) = (with(winding + TWO_SIDED), with(winding));
            let ids = both
                .ids
                .iter()
                .zip(&culled.ids)
                .filter(|(a, b)| a != b)
                .count();
            assert_eq!(ids, 0, "scene {scene}, {what}: ids of {ids} pixels differ");
            assert!(
                both.masks == culled.masks,
                "scene {scene}, {what}: silhouettes differ"
            );
            assert_eq!(
                both.full, culled.full,
                "scene {scene}, {what}: whole silhouettes"
            );
            // Depth: at a silhouette's fold the two-sided depth test can keep a back face (the grazed
            // fold edge) where the culled frame has the front face the ray enters. Rare; in these
            // scenes hundredths of a millimetre (on the Linemod example one pixel in ten million
            // moved by 4 mm, where the front face entered lies behind the grazed edge).
            let mut planes = vec![(&both.depth, &culled.depth)];
            let (a, b) = (both.instance_depth.as_ref(), culled.instance_depth.as_ref());
            planes.extend(a.unwrap().iter().zip(b.unwrap()));
            for (a, b) in planes {
                let (n, worst) = differ(a, b);
                depth_differs += n;
                depth_compared += a.iter().filter(|&&z| z != 0.0).count();
                assert!(
                    worst < 0.05,
                    "scene {scene}, {what}: depth differs at {n} pixels, by up to {worst} mm"
                );
            }
            if scene < 5 {
                covered += both.ids.iter().filter(|&&i| i != 0).count();
            } else {
                assert!(
                    both.ids.iter().all(|&i| i == 1),
                    "from inside the rock its inside covers the image"
                );
            }
        }
    }
    assert!(covered > 20_000, "objects cover {covered} pixels");
    assert!(leaving > 0 && reflected > 0);
    assert!(
        depth_differs * 10_000 <= depth_compared,
        "depth differs at {depth_differs} of {depth_compared} compared pixels"
    );
    eprintln!("depth differs at {depth_differs} of {depth_compared} compared pixels");
}

/// The depth `eval` compares for VSD (each model drawn alone, `instance_depth`, several in one frame)
/// against a ray cast of each model alone: a pixel disagrees when one side has the model and the other
/// not, or their depths differ by more than 1 mm. At most 0.1% of the image's pixels disagree.
#[test]
fn vsd_model_depth_agrees_with_a_ray_cast_of_each_model_alone() {
    let meshes = linemod_or(
        "VSD depth vs ray cast on Linemod",
        &[Builtin::Mug, Builtin::Can, Builtin::Rock],
    );
    let cam = Camera::LINEMOD;
    let mut gpu = renderer();
    let bvhs = upload_with_bvhs(&mut gpu, &meshes);
    let mut r = rng(43);
    let (mut differ, mut pixels, mut silhouettes) = (0usize, 0usize, 0usize);
    for _ in 0..3 {
        // Each model twice (an estimate and its ground truth, as eval draws them), overlapping.
        let draws: Vec<DrawInstance> = (0..2 * meshes.len())
            .map(|i| {
                let k = i % meshes.len();
                let (lo, hi) = meshes[k].bbox();
                let mut p = random_pose(&mut r, 0.5 * (lo + hi), 700.0);
                p.t.x += (k as f64 - 1.0) * 60.0;
                DrawInstance {
                    mesh: k as u64,
                    pose: p,
                }
            })
            .collect();
        let f = gpu
            .render_geometry(
                &cam,
                &draws,
                GeometryOptions {
                    instance_depth: true,
                    annotated: Some(0),
                },
            )
            .unwrap();
        let depths = f.instance_depth.unwrap();
        for (d, depth) in draws.iter().zip(&depths) {
            let k = d.mesh as usize;
            let reference = reference_frame(
                &cam,
                &[PosedBvh {
                    bvh: &bvhs[k],
                    pose: d.pose,
                }],
            );
            for (&g, &rd) in depth.iter().zip(&reference.depth) {
                silhouettes += (g > 0.0 || rd > 0.0) as usize;
                if (g > 0.0) != (rd > 0.0) || (g - rd).abs() > 1.0 {
                    differ += 1;
                }
            }
            pixels += depth.len();
        }
    }
    eprintln!(
        "{differ} of {pixels} pixels ({:.4}%; {:.3}% of the silhouettes' {silhouettes}) differ",
        100.0 * differ as f64 / pixels as f64,
        100.0 * differ as f64 / silhouettes as f64
    );
    assert!(silhouettes > 50_000, "too small: {silhouettes}");
    assert!(
        differ * 1000 <= pixels,
        "{differ} of {pixels} pixels differ"
    );
}
