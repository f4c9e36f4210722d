//! The range and bound checks of a spec ([`JobSpec::validate`]); each error names its JSON path.

use super::camera::camera_preset;
use super::{
    fail, CameraSpec, Counts, JobSpec, KeypointSpec, LightSpec, MaterialSpec, ObjectEntry,
    OutputSpec, SceneSpec, SpecError, CAMERA_PRESETS, MAX_CHUNK_SIZE, MAX_IMAGES, MAX_IMAGE_SIDE,
    MAX_OBJECTS_PER_SCENE, MAX_VIEWS,
};
use crate::objects::card::CardParams;

/// The card parameters' bounds ([`CardParams::validate`]: N in [8, 4096], k in [1, N - 1], c in (0, 1));
/// `prefix` is prepended to the field names in errors (`keypoints.` in a job spec).
pub fn check_card_params(prefix: &str, n: usize, k: usize, c: f64) -> Result<(), SpecError> {
    match (CardParams { n, k, c }).validate() {
        Ok(()) => Ok(()),
        Err(crate::objects::ObjectError::Parameter { name, message }) => {
            fail(&format!("{prefix}{name}"), message)
        }
        Err(e) => fail(prefix.trim_end_matches('.'), e.to_string()),
    }
}

fn range_f(path: &str, r: [f64; 2], lo: f64, hi: f64) -> Result<(), SpecError> {
    for (i, v) in r.iter().enumerate() {
        if !(v.is_finite() && *v >= lo && *v <= hi) {
            return fail(
                &format!("{path}[{i}]"),
                format!("must be in [{lo}, {hi}], got {v}"),
            );
        }
    }
    if r[1] < r[0] {
        let name = path.rsplit('.').next().unwrap_or(path);
        return fail(
            &format!("{path}[1]"),
            format!("must be >= {name}[0] ({}), got {}", r[0], r[1]),
        );
    }
    Ok(())
}

/// One number in `[lo, hi]`.
fn value_f(path: &str, v: f64, lo: f64, hi: f64) -> Result<(), SpecError> {
    if !(v.is_finite() && (lo..=hi).contains(&v)) {
        return fail(path, format!("must be in [{lo}, {hi}], got {v}"));
    }
    Ok(())
}

fn range_u(path: &str, r: [u32; 2], lo: u32, hi: u32) -> Result<(), SpecError> {
    range_f(path, [r[0] as f64, r[1] as f64], lo as f64, hi as f64)
}

/// Checks `objects` (at least one entry) and `distractors`: every entry's built-in name, ids, scale and
/// obj_id.
fn check_object_lists(
    objects: &[ObjectEntry],
    distractors: &[ObjectEntry],
) -> Result<(), SpecError> {
    if objects.is_empty() {
        return fail("objects", "must list at least one object");
    }
    for (list, entries) in [("objects", objects), ("distractors", distractors)] {
        for (i, e) in entries.iter().enumerate() {
            check_object_entry(&format!("{list}[{i}]"), e)?;
        }
    }
    Ok(())
}

/// Checks one object entry; `p` is its JSON path (`objects[0]`).
fn check_object_entry(p: &str, e: &ObjectEntry) -> Result<(), SpecError> {
    match e {
        ObjectEntry::Builtin { builtin }
            if crate::objects::Builtin::from_name(builtin).is_none() =>
        {
            fail(
                &format!("{p}.builtin"),
                format!(
                    "unknown built-in `{builtin}` (expected mug, can, brick, sphere, rock or spool)"
                ),
            )
        }
        ObjectEntry::Models { ids: Some(ids), .. } if ids.is_empty() => {
            fail(&format!("{p}.ids"), "must not be empty (omit it for all)")
        }
        ObjectEntry::Mesh { scale, obj_id, .. } | ObjectEntry::Uploaded { scale, obj_id, .. } => {
            if !(scale.is_finite() && *scale > 0.0) {
                return fail(&format!("{p}.scale"), format!("must be > 0, got {scale}"));
            }
            if *obj_id == 0 {
                return fail(&format!("{p}.obj_id"), "must be >= 1");
            }
            Ok(())
        }
        ObjectEntry::Recon { obj_id: 0, .. } => fail(&format!("{p}.obj_id"), "must be >= 1"),
        _ => Ok(()),
    }
}

/// Checks `counts`; `has_distractors`: whether `distractors` lists any object.
fn check_counts(c: &Counts, has_distractors: bool) -> Result<(), SpecError> {
    if c.images == 0 || c.images > MAX_IMAGES {
        return fail(
            "counts.images",
            format!("must be in [1, {MAX_IMAGES}], got {}", c.images),
        );
    }
    if c.views_per_scene == 0 || c.views_per_scene > MAX_VIEWS {
        return fail(
            "counts.views_per_scene",
            format!("must be in [1, {MAX_VIEWS}], got {}", c.views_per_scene),
        );
    }
    range_u(
        "counts.objects_per_scene",
        c.objects_per_scene,
        1,
        MAX_OBJECTS_PER_SCENE,
    )?;
    range_u(
        "counts.distractors_per_scene",
        c.distractors_per_scene,
        0,
        MAX_OBJECTS_PER_SCENE,
    )?;
    if c.distractors_per_scene[1] > 0 && !has_distractors {
        return fail(
            "counts.distractors_per_scene",
            "asks for distractors but `distractors` lists no objects",
        );
    }
    Ok(())
}

/// Checks `camera`: a known preset, or intrinsics with positive focal lengths, image sides in
/// [1, [`MAX_IMAGE_SIDE`]] and a finite principal point (a `camera.json` is checked when read).
fn check_camera(camera: &CameraSpec) -> Result<(), SpecError> {
    match camera {
        CameraSpec::Preset { preset } => {
            if camera_preset(preset).is_none() {
                return fail(
                    "camera.preset",
                    format!(
                        "unknown preset `{preset}` (expected {})",
                        CAMERA_PRESETS.join(" or ")
                    ),
                );
            }
        }
        CameraSpec::File { .. } => {}
        CameraSpec::Intrinsics {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        } => {
            for (name, v) in [("fx", fx), ("fy", fy)] {
                if !(v.is_finite() && *v > 0.0) {
                    return fail(&format!("camera.{name}"), format!("must be > 0, got {v}"));
                }
            }
            for (name, v) in [("width", width), ("height", height)] {
                if *v == 0 || *v > MAX_IMAGE_SIDE {
                    return fail(
                        &format!("camera.{name}"),
                        format!("must be in [1, {MAX_IMAGE_SIDE}], got {v}"),
                    );
                }
            }
            for (name, v) in [("cx", cx), ("cy", cy)] {
                if !v.is_finite() {
                    return fail(&format!("camera.{name}"), "must be a finite number");
                }
            }
        }
    }
    Ok(())
}

/// Checks the `scene` sampling ranges and spread.
fn check_scene(s: &SceneSpec) -> Result<(), SpecError> {
    range_f("scene.camera_distance", s.camera_distance, 10.0, 100_000.0)?;
    range_f("scene.elevation_deg", s.elevation_deg, 1.0, 90.0)?;
    range_f("scene.roll_deg", s.roll_deg, -180.0, 180.0)?;
    value_f("scene.spread", s.spread, 0.1, 100.0)?;
    // Checked whatever the placement, as JSON Schema states it; only `placement: "drop"` reads it.
    if let Some(ph) = &s.physics {
        for (name, v, lo, hi) in [
            ("time_step_s", ph.time_step_s, 0.001, 0.1),
            ("friction", ph.friction, 0.0, 1000.0),
            ("linear_damping", ph.linear_damping, 0.0, 0.999),
            ("angular_damping", ph.angular_damping, 0.0, 0.999),
            ("mass_kg", ph.mass_kg, 0.001, 1000.0),
            ("substeps", ph.substeps as f64, 1.0, 100.0),
            ("solver_iterations", ph.solver_iterations as f64, 1.0, 100.0),
        ] {
            value_f(&format!("scene.physics.{name}"), v, lo, hi)?;
        }
    }
    check_scene_rules(s)
}

/// Checks the room, the start box, the camera rules and the occlusion target (their schema bounds).
fn check_scene_rules(s: &SceneSpec) -> Result<(), SpecError> {
    if let Some(r) = &s.room {
        value_f("scene.room.size_mm", r.size_mm, 500.0, 20_000.0)?;
        range_f(
            "scene.room.ceiling.strength",
            r.ceiling.strength,
            0.0,
            100.0,
        )?;
        range_f("scene.room.ceiling.colour", r.ceiling.colour, 0.0, 1.0)?;
        range_f(
            "scene.room.point_light.energy",
            r.point_light.energy,
            0.0,
            10_000.0,
        )?;
        range_f(
            "scene.room.point_light.colour",
            r.point_light.colour,
            0.0,
            1.0,
        )?;
        range_f(
            "scene.room.point_light.shell_mm",
            r.point_light.shell_mm,
            0.0,
            20_000.0,
        )?;
        if let Some(radius) = r.point_light.radius_mm {
            value_f(
                "scene.room.point_light.radius_mm",
                radius,
                0.0,
                super::room::MAX_RADIUS_MM,
            )?;
        }
    }
    if let Some(b) = s.placement_box_mm {
        range_f("scene.placement_box_mm", b, 10.0, 10_000.0)?;
    }
    if let Some(n) = s.poi_objects {
        value_f(
            "scene.poi_objects",
            n as f64,
            1.0,
            super::MAX_OBJECTS_PER_SCENE as f64,
        )?;
    }
    if let Some(d) = s.min_view_distance {
        value_f("scene.min_view_distance", d, 0.0, 10_000.0)?;
    }
    if let Some(o) = &s.occlusion {
        range_f("scene.occlusion.visib_fract", o.visib_fract, 0.0, 1.0)?;
        value_f("scene.occlusion.fraction", o.fraction, 0.0, 1.0)?;
        value_f("scene.occlusion.candidates", o.candidates as f64, 1.0, 64.0)?;
    }
    Ok(())
}

/// Checks the `lights` ranges.
fn check_lights(l: &LightSpec) -> Result<(), SpecError> {
    match l.environment_map {
        None => range_u("lights.key_lights", l.key_lights, 1, 2)?,
        Some(_) => range_u("lights.key_lights", l.key_lights, 0, 2)?,
    }
    range_f(
        "lights.environment_yaw_deg",
        l.environment_yaw_deg,
        0.0,
        360.0,
    )?;
    range_f("lights.intensity", l.intensity, 0.0, 100.0)?;
    range_f("lights.elevation_deg", l.elevation_deg, 5.0, 90.0)?;
    range_f("lights.environment", l.environment, 0.0, 10.0)
}

/// Checks the `materials` ranges and colour jitter.
fn check_materials(m: &MaterialSpec) -> Result<(), SpecError> {
    range_f("materials.roughness", m.roughness, 0.02, 1.0)?;
    range_f("materials.metallic", m.metallic, 0.0, 1.0)?;
    if !(m.base_color_jitter.is_finite() && (0.0..=0.5).contains(&m.base_color_jitter)) {
        return fail(
            "materials.base_color_jitter",
            format!("must be in [0, 0.5], got {}", m.base_color_jitter),
        );
    }
    Ok(())
}

/// Checks `keypoints`: the card parameters and the visible fraction.
fn check_keypoints(k: &KeypointSpec) -> Result<(), SpecError> {
    check_card_params("keypoints.", k.n, k.k, k.c)?;
    if !(0.0..=1.0).contains(&k.min_visible_fraction) {
        return fail(
            "keypoints.min_visible_fraction",
            format!("must be in [0, 1], got {}", k.min_visible_fraction),
        );
    }
    Ok(())
}

/// Checks `output`: JPEG quality, depth scale and chunk size.
fn check_output(o: &OutputSpec) -> Result<(), SpecError> {
    if !(1..=100).contains(&o.jpeg_quality) {
        return fail(
            "output.jpeg_quality",
            format!("must be in [1, 100], got {}", o.jpeg_quality),
        );
    }
    if !(o.depth_scale.is_finite() && o.depth_scale > 0.0 && o.depth_scale <= 100.0) {
        return fail(
            "output.depth_scale",
            format!("must be in (0, 100], got {}", o.depth_scale),
        );
    }
    if o.chunk_size == 0 || o.chunk_size > MAX_CHUNK_SIZE {
        return fail(
            "output.chunk_size",
            format!("must be in [1, {MAX_CHUNK_SIZE}], got {}", o.chunk_size),
        );
    }
    Ok(())
}

impl JobSpec {
    /// Checks every range and bound.
    pub fn validate(&self) -> Result<(), SpecError> {
        check_object_lists(&self.objects, &self.distractors)?;
        check_counts(&self.counts, !self.distractors.is_empty())?;
        check_camera(&self.camera)?;
        check_scene(&self.scene)?;
        check_lights(&self.lights)?;
        check_materials(&self.materials)?;
        check_keypoints(&self.keypoints)?;
        check_output(&self.output)?;
        if let Some(r) = &self.render {
            r.check()?;
        }
        Ok(())
    }
}
