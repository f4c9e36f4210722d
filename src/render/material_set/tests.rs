use super::test_sets::*;
use super::*;
use std::path::Path;

const LIMITS: ReadLimits = ReadLimits::DEFAULT;

fn rgba(img: &image::RgbImage) -> Vec<u8> {
    image::DynamicImage::ImageRgb8(img.clone())
        .into_rgba8()
        .into_raw()
}

fn name_of(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

#[test]
fn file_names_of_both_schemes_are_classified_case_insensitively() {
    use MapKind::*;
    use NamingScheme::*;
    let cases: &[(&str, Option<(MapKind, NamingScheme)>)] = &[
        ("Bricks059_1K-JPG_Color.jpg", Some((Colour, AmbientCg))),
        ("BRICKS059_2K-PNG_COLOR.PNG", Some((Colour, AmbientCg))),
        ("Bricks059_1K-JPG_NormalGL.jpg", Some((NormalGl, AmbientCg))),
        ("Bricks059_1K-JPG_NormalDX.jpg", Some((NormalDx, AmbientCg))),
        (
            "Bricks059_1K-JPG_Roughness.jpg",
            Some((Roughness, AmbientCg)),
        ),
        (
            "Bricks059_1K-JPG_AmbientOcclusion.jpg",
            Some((Occlusion, AmbientCg)),
        ),
        ("Metal01_1K-PNG_Metalness.png", Some((Metalness, AmbientCg))),
        (
            "Bricks059_1K-JPG_Displacement.jpg",
            Some((Ignored, AmbientCg)),
        ),
        ("brick_wall_001_diff_1k.jpg", Some((Colour, PolyHaven))),
        ("brick_wall_001_Diffuse_16K.jpeg", Some((Colour, PolyHaven))),
        ("rock_col_2k.png", Some((Colour, PolyHaven))),
        ("rock_albedo.png", Some((Colour, PolyHaven))),
        ("rock_BaseColor_4k.png", Some((Colour, PolyHaven))),
        ("brick_wall_001_nor_gl_1k.png", Some((NormalGl, PolyHaven))),
        ("brick_wall_001_nor_dx_1k.png", Some((NormalDx, PolyHaven))),
        ("brick_wall_001_rough_1k.jpg", Some((Roughness, PolyHaven))),
        ("brick_wall_001_ao_1k.jpg", Some((Occlusion, PolyHaven))),
        ("brick_wall_001_arm_1k.jpg", Some((Arm, PolyHaven))),
        ("brick_wall_001_metal_1k.png", Some((Metalness, PolyHaven))),
        ("brick_wall_001_disp_1k.png", Some((Ignored, PolyHaven))),
        // Not maps: other extensions, hidden files (macOS resource forks), previews, bare suffixes.
        ("brick_wall_001_nor_gl_1k.exr", None),
        ("Bricks059_1K-JPG_Color.tif", None),
        ("._Bricks059_1K-JPG_Color.jpg", None),
        ("Bricks059.png", None),
        ("Bricks059_1K-JPG_Opacity.jpg", None),
        ("_color.png", None),
        ("diff_1k.jpg", None),
        ("notes.txt", None),
    ];
    for (name, want) in cases {
        assert_eq!(classify_file_name(name), *want, "{name}");
    }
}

#[test]
fn both_schemes_are_listed_with_every_map_in_its_slot_and_load_to_the_same_orm() {
    let dir = tempfile::tempdir().unwrap();
    write_test_material_set(dir.path(), NamingScheme::AmbientCg, "Bricks", 64, 7).unwrap();
    write_test_material_set(dir.path(), NamingScheme::PolyHaven, "planks", 64, 7).unwrap();
    let sets = list_material_sets(dir.path()).unwrap();
    let names: Vec<&str> = sets.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["Bricks", "planks"]);

    let (acg, ph) = (&sets[0], &sets[1]);
    assert_eq!(acg.scheme, NamingScheme::AmbientCg);
    assert_eq!(acg.folder, dir.path().join("Bricks"));
    let files: Vec<String> = acg.files().iter().map(|p| name_of(p)).collect();
    assert_eq!(
        files,
        [
            "Bricks_1K-JPG_Color.jpg",
            "Bricks_1K-PNG_NormalGL.png",
            "Bricks_1K-PNG_Roughness.png",
            "Bricks_1K-PNG_AmbientOcclusion.png",
            "Bricks_1K-PNG_Metalness.png",
        ]
    );
    assert_eq!(acg.normal.as_ref().unwrap().1, NormalConvention::OpenGl);
    assert!(acg.arm.is_none());

    assert_eq!(ph.scheme, NamingScheme::PolyHaven);
    let files: Vec<String> = ph.files().iter().map(|p| name_of(p)).collect();
    assert_eq!(
        files,
        [
            "planks_diff_1k.jpg",
            "planks_nor_gl_1k.png",
            "planks_arm_1k.png"
        ]
    );
    assert!(ph.roughness.is_none() && ph.occlusion.is_none() && ph.metalness.is_none());

    let (a, p) = (acg.load(&LIMITS).unwrap(), ph.load(&LIMITS).unwrap());
    assert_eq!(a.name, "Bricks");
    for set in [&a, &p] {
        assert_eq!((set.colour.width, set.colour.height), (64, 64));
        // The colour map is a JPEG: close to the checker in each cell's middle.
        let want = test_colour(64, 7);
        for (x, y) in [(4, 4), (12, 36), (60, 60)] {
            let got = &set.colour.data[((y * 64 + x) * 4) as usize..][..3];
            let exp = want.get_pixel(x, y).0;
            for k in 0..3 {
                assert!(got[k].abs_diff(exp[k]) <= 12, "{x},{y}: {got:?} vs {exp:?}");
            }
        }
        assert_eq!(set.normal.as_ref().unwrap().data, rgba(&test_normal_gl(64)));
        let all = OrmChannels {
            occlusion: true,
            roughness: true,
            metallic: true,
        };
        assert_eq!(set.orm_channels, all);
    }
    // Separate AO/roughness/metalness maps and the ARM map of the same values give the same ORM map.
    assert_eq!(a.orm, p.orm);
    assert_eq!(a.orm.unwrap().data, rgba(&test_arm(64, 7)));
}

#[test]
fn a_directx_normal_is_flipped_to_opengl_and_an_opengl_one_is_preferred() {
    let dir = tempfile::tempdir().unwrap();
    let folder = write_test_material_set(dir.path(), NamingScheme::PolyHaven, "dx", 64, 1).unwrap();
    let gl_path = folder.join(file_name(NamingScheme::PolyHaven, "dx", TestMap::NormalGl));
    let dx_path = folder.join(file_name(NamingScheme::PolyHaven, "dx", TestMap::NormalDx));
    let gl = test_normal_gl(64);
    let dx = to_directx(&gl);
    dx.save(&dx_path).unwrap();

    // Both present: the OpenGL map is used.
    let sets = list_material_sets(dir.path()).unwrap();
    assert_eq!(
        sets[0].normal,
        Some((gl_path.clone(), NormalConvention::OpenGl))
    );
    assert!(!sets[0].files().contains(&dx_path.as_path()));

    std::fs::remove_file(&gl_path).unwrap();
    let sets = list_material_sets(dir.path()).unwrap();
    assert_eq!(sets[0].normal, Some((dx_path, NormalConvention::DirectX)));
    let set = sets[0].load(&LIMITS).unwrap();
    let normal = set.normal.unwrap();
    assert_eq!(normal.data, rgba(&gl));
    // The upper slope of cell (0, 0)'s bump (cells are 8 px): leans up in OpenGL (G > 128), down in
    // the DirectX file.
    let (x, y) = (4u32, 1u32);
    assert!(dx.get_pixel(x, y).0[1] < 100, "{:?}", dx.get_pixel(x, y));
    assert!(normal.data[((y * 64 + x) * 4 + 1) as usize] > 155);
}

#[test]
fn missing_maps_leave_their_orm_channels_at_the_defaults() {
    let dir = tempfile::tempdir().unwrap();
    let folder = write_test_material_set(dir.path(), NamingScheme::AmbientCg, "m", 32, 3).unwrap();
    for map in [TestMap::Occlusion, TestMap::Metalness, TestMap::NormalGl] {
        std::fs::remove_file(folder.join(file_name(NamingScheme::AmbientCg, "m", map))).unwrap();
    }
    let set = list_material_sets(dir.path()).unwrap()[0]
        .load(&LIMITS)
        .unwrap();
    assert!(set.normal.is_none());
    assert_eq!(
        set.orm_channels,
        OrmChannels {
            occlusion: false,
            roughness: true,
            metallic: false
        }
    );
    let orm = set.orm.unwrap();
    let rough = test_roughness(32);
    for (i, px) in orm.data.chunks_exact(4).enumerate() {
        let x = i as u32 % 32;
        assert_eq!(px, [255, rough.get_pixel(x, 0).0[0], 0, 255]);
    }

    // Colour only: no ORM map at all.
    std::fs::remove_file(folder.join(file_name(NamingScheme::AmbientCg, "m", TestMap::Roughness)))
        .unwrap();
    let set = list_material_sets(dir.path()).unwrap()[0]
        .load(&LIMITS)
        .unwrap();
    assert!(set.orm.is_none() && set.normal.is_none());
    assert_eq!(set.orm_channels, OrmChannels::default());
}

#[test]
fn a_set_without_a_colour_map_is_an_error_naming_its_folder() {
    let dir = tempfile::tempdir().unwrap();
    write_test_material_set(dir.path(), NamingScheme::PolyHaven, "good", 16, 1).unwrap();
    let folder =
        write_test_material_set(dir.path(), NamingScheme::AmbientCg, "bad", 16, 1).unwrap();
    std::fs::remove_file(folder.join(file_name(NamingScheme::AmbientCg, "bad", TestMap::Colour)))
        .unwrap();
    let e = list_material_sets(dir.path()).unwrap_err();
    assert!(
        matches!(&e, MaterialSetError::NoColourMap { folder: f, .. } if *f == folder),
        "{e}"
    );
    assert_eq!(e.path(), folder);
    let msg = e.to_string();
    assert!(msg.starts_with(&folder.display().to_string()), "{msg}");
    for want in ["bad_1K-PNG_Roughness.png", "_Color.jpg", "_diff_<res>"] {
        assert!(msg.contains(want), "{want}: {msg}");
    }
}

#[test]
fn a_folder_without_sets_and_duplicate_maps_are_errors_naming_the_folder() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("notes")).unwrap();
    std::fs::write(dir.path().join("notes/readme.txt"), "hello").unwrap();
    std::fs::write(dir.path().join("cover.png"), "not read").unwrap();
    let e = list_material_sets(dir.path()).unwrap_err();
    assert!(matches!(e, MaterialSetError::NoSets { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.starts_with(&dir.path().display().to_string()), "{msg}");
    assert!(
        msg.contains("_Color.jpg|png") && msg.contains("_diff_<res>"),
        "{msg}"
    );

    let missing = dir.path().join("missing");
    let e = list_material_sets(&missing).unwrap_err();
    assert!(matches!(e, MaterialSetError::ReadFolder { .. }), "{e}");
    assert_eq!(e.path(), missing);

    let folder =
        write_test_material_set(dir.path(), NamingScheme::PolyHaven, "two", 16, 1).unwrap();
    test_colour(16, 2)
        .save(folder.join("two_diff_2k.png"))
        .unwrap();
    let e = list_material_sets(dir.path()).unwrap_err();
    assert!(
        matches!(
            e,
            MaterialSetError::Duplicate {
                kind: MapKind::Colour,
                ..
            }
        ),
        "{e}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("two_diff_1k.jpg") && msg.contains("two_diff_2k.png"),
        "{msg}"
    );
}

#[test]
fn a_corrupt_jpeg_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let folder = write_test_material_set(dir.path(), NamingScheme::AmbientCg, "c", 32, 1).unwrap();
    let colour = folder.join(file_name(NamingScheme::AmbientCg, "c", TestMap::Colour));
    let bytes = std::fs::read(&colour).unwrap();
    std::fs::write(&colour, &bytes[..20]).unwrap(); // a JPEG start with no frame
    let sets = list_material_sets(dir.path()).unwrap(); // listing reads nothing
    let e = sets[0].load(&LIMITS).unwrap_err();
    assert!(
        matches!(
            &e,
            MaterialSetError::Image {
                kind: MapKind::Colour,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(e.path(), colour);
    let msg = e.to_string();
    assert!(msg.starts_with(&colour.display().to_string()), "{msg}");
    assert!(msg.contains("colour map of material set \"c\""), "{msg}");

    // A corrupt data map, not a JPEG at all: named too.
    std::fs::write(&colour, &bytes).unwrap();
    let rough = folder.join(file_name(NamingScheme::AmbientCg, "c", TestMap::Roughness));
    std::fs::write(&rough, b"garbage").unwrap();
    let e = sets[0].load(&LIMITS).unwrap_err();
    assert_eq!(e.path(), rough);
    assert!(e.to_string().contains("roughness map"), "{e}");
}

#[test]
fn reads_are_bounded_by_the_read_limits() {
    let dir = tempfile::tempdir().unwrap();
    write_test_material_set(dir.path(), NamingScheme::PolyHaven, "big", 64, 1).unwrap();
    let tight = ReadLimits {
        max_image_pixels: 1000,
        ..ReadLimits::DEFAULT
    };
    let e = list_material_sets(dir.path()).unwrap()[0]
        .load(&tight)
        .unwrap_err();
    assert!(e.to_string().contains("--max-image-pixels"), "{e}");
}

#[test]
fn sets_are_listed_sorted_by_name_whatever_the_creation_order() {
    let dir = tempfile::tempdir().unwrap();
    for (name, scheme) in [
        ("c", NamingScheme::PolyHaven),
        ("a", NamingScheme::AmbientCg),
        ("B", NamingScheme::PolyHaven),
        ("b", NamingScheme::AmbientCg),
    ] {
        write_test_material_set(dir.path(), scheme, name, 8, 1).unwrap();
    }
    std::fs::create_dir(dir.path().join("empty")).unwrap();
    std::fs::create_dir(dir.path().join(".hidden")).unwrap();
    test_colour(8, 1)
        .save(dir.path().join(".hidden/x_diff_1k.png"))
        .unwrap();
    let sets = list_material_sets(dir.path()).unwrap();
    let names: Vec<&str> = sets.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["B", "a", "b", "c"]);
    assert_eq!(sets, list_material_sets(dir.path()).unwrap());

    // The folder of one set is itself a set.
    let one = list_material_sets(&dir.path().join("b")).unwrap();
    assert_eq!(one.len(), 1);
    assert_eq!(one[0], sets[2]);
}

#[test]
fn a_smaller_roughness_map_is_resized_to_the_colour_map_and_large_sets_are_capped() {
    let dir = tempfile::tempdir().unwrap();
    let folder = write_test_material_set(dir.path(), NamingScheme::AmbientCg, "r", 64, 1).unwrap();
    test_roughness(16)
        .save(folder.join(file_name(NamingScheme::AmbientCg, "r", TestMap::Roughness)))
        .unwrap();
    let files = &list_material_sets(dir.path()).unwrap()[0];
    let set = files.load(&LIMITS).unwrap();
    let orm = set.orm.unwrap();
    assert_eq!((orm.width, orm.height), (64, 64));
    let g = |x: u32, y: u32| orm.data[((y * 64 + x) * 4 + 1) as usize];
    for y in [0, 31, 63] {
        assert!(g(0, y) <= 12 && g(63, y) >= 243, "{} {}", g(0, y), g(63, y));
        assert!(
            (1..64).all(|x| g(x, y) >= g(x - 1, y)),
            "row {y} not increasing"
        );
    }
    // Occlusion and metalness, at 64 px already, are unchanged.
    let ao = test_occlusion(64);
    assert_eq!(
        orm.data[((5 * 64 + 9) * 4) as usize],
        ao.get_pixel(9, 5).0[0]
    );

    let small = files.load_with_max_side(&LIMITS, 32).unwrap();
    assert_eq!((small.colour.width, small.colour.height), (32, 32));
    for m in [small.normal.as_ref().unwrap(), small.orm.as_ref().unwrap()] {
        assert_eq!((m.width, m.height, m.data.len()), (32, 32, 32 * 32 * 4));
    }
    assert_eq!(capped_size(4096, 2048, 2048), (2048, 1024));
    assert_eq!(capped_size(100, 3000, 2048), (68, 2048));
    assert_eq!(capped_size(1000, 10, 2048), (1000, 10));
    assert_eq!(capped_size(5000, 1, 2048), (2048, 1));
}
