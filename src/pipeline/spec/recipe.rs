//! `scene.recipe`: presets that reproduce BlenderProc's BOP-challenge scripts
//! (`examples/datasets/bop_challenge/main_*.py` at BlenderProc commit a80f75d, v2.8.0). A recipe is
//! a list of spec fields, each with the script line it came from; [`expand`] writes them into a spec's
//! JSON beneath what the spec gives (any field the spec gives wins), before the spec is read, so
//! validation sees, and `job.json` records, the expanded spec. A recipe never sets the camera
//! intrinsics or the objects. docs/recipes.md holds the same table (a test keeps them equal).

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// A preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Recipe {
    /// `main_ycbv_random.py`: 21 targets and 6 distractors dropped in a 4 m room.
    BopYcbv,
    /// `main_tless_random.py`: 20 targets and 6 distractors dropped in a 4 m room.
    BopTless,
    /// `main_lm_upright.py`: 15 targets and 9 distractors upright on the floor, no physics.
    BopLmUpright,
}

/// One preset value: the spec field (dotted path), its JSON value, and its source line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecipeRow {
    pub field: &'static str,
    pub value: &'static str,
    pub source: &'static str,
}

const fn row(field: &'static str, value: &'static str, source: &'static str) -> RecipeRow {
    RecipeRow {
        field,
        value,
        source,
    }
}

/// The drop and the room, the same in `main_ycbv_random.py` and `main_tless_random.py` (line numbers
/// of the ycbv script; the tless script's differ by at most 4).
const DROP_ROOM: [RecipeRow; 11] = [
    row(
        "scene.placement",
        "\"drop\"",
        "L98-107: `sample_poses(...)`, then `simulate_physics_and_fix_final_poses(...)`",
    ),
    row(
        "scene.physics.time_step_s",
        "0.041666666666666664",
        "Blender's default 24 frames per second (BlenderProc sets no fps)",
    ),
    row(
        "scene.physics.substeps",
        "20",
        "L106: `substeps_per_frame=20`",
    ),
    row(
        "scene.physics.solver_iterations",
        "25",
        "L107: `solver_iters=25`",
    ),
    row(
        "scene.physics.friction",
        "100.0",
        "L79: `enable_rigidbody(True, mass=1.0, friction=100.0, ...)`",
    ),
    row(
        "scene.physics.linear_damping",
        "0.99",
        "L79: `linear_damping=0.99`",
    ),
    row(
        "scene.physics.angular_damping",
        "0.99",
        "L79: `angular_damping=0.99`",
    ),
    row("scene.physics.mass_kg", "1.0", "L79: `mass=1.0`"),
    row(
        "scene.room.size_mm",
        "4000.0",
        "L32-36: floor and walls `scale=[2, 2, 1]` (4 m), walls centred at 2 m",
    ),
    row(
        "scene.room.ceiling.strength",
        "[3.0, 6.0]",
        "L83: `emission_strength=np.random.uniform(3, 6)`",
    ),
    row(
        "scene.room.ceiling.colour",
        "[0.5, 1.0]",
        "L84: `emission_color=np.random.uniform([0.5, 0.5, 0.5, 1.0], [1.0, 1.0, 1.0, 1.0])`",
    ),
];

/// The camera rules of the three scripts but its radius (ycbv line numbers).
const CAMERA: [RecipeRow; 5] = [
    row("counts.views_per_scene", "25", "L112-113: `while cam_poses < 25:`"),
    row("scene.elevation_deg", "[5.0, 89.0]", "L115-119: `shell(..., elevation_min=5, elevation_max=89)`"),
    row("scene.min_view_distance", "300.0", "L128: `perform_obstacle_in_view_check(cam2world_matrix, {\"min\": 0.3}, bop_bvh_tree)`"),
    row("scene.room.point_light.colour", "[0.5, 1.0]", "L86: `light_point.set_color(np.random.uniform([0.5, 0.5, 0.5], [1, 1, 1]))`"),
    row("scene.room.point_light.shell_mm", "[1000.0, 1500.0]", "L87-89: `shell(center=[0, 0, 0], radius_min=1, radius_max=1.5, elevation_min=5, elevation_max=89)`"),
];

const YCBV: [RecipeRow; 10] = [
    row("counts.objects_per_scene", "[21, 21]", "L66: `np.random.choice(target_bop_objs, size=21, replace=False)`"),
    row("counts.distractors_per_scene", "[6, 6]", "L67-69: 2 T-LESS, 2 HB and 2 TYO-L distractors, `size=2, replace=False` each"),
    row("scene.room.point_light.energy", "[200.0, 200.0]", "L47: `light_point.set_energy(200)`"),
    row("materials.roughness", "[0.02, 1.0]", "L77: `Roughness` `np.random.uniform(0, 1.0)` (0.02: this renderer's lower bound)"),
    row("materials.metallic", "[0.0, 0.0]", "not set: the Principled BSDF's default 0"),
    row("scene.camera_distance", "[610.0, 1240.0]", "L115-119: `shell(center=[0, 0, 0], radius_min=0.61, radius_max=1.24, ...)`"),
    row("scene.roll_deg", "[-180.0, 180.0]", "L123: `inplane_rot=np.random.uniform(-3.14159, 3.14159)`"),
    row("scene.poi_objects", "15", "L121: `compute_poi(np.random.choice(sampled_target_bop_objs, size=15, replace=False))`"),
    row("scene.placement_box_mm", "[200.0, 300.0]", "L53-57: box corners `np.random.uniform([-0.3, -0.3, 0.0], [-0.2, -0.2, 0.0])` .. `np.random.uniform([0.2, 0.2, 0.4], [0.3, 0.3, 0.6])`"),
    row("lights.intensity", "[0.0, 0.0]", "no key light: only the ceiling and the point light (L41-47)"),
];

const TLESS: [RecipeRow; 10] = [
    row(
        "counts.objects_per_scene",
        "[20, 20]",
        "L66: `np.random.choice(target_bop_objs, size=20, replace=False)`",
    ),
    row(
        "counts.distractors_per_scene",
        "[6, 6]",
        "L67-69: 2 ITODD, 2 YCB-V and 2 HB distractors",
    ),
    row(
        "scene.room.point_light.energy",
        "[100.0, 100.0]",
        "L47: `light_point.set_energy(100)`",
    ),
    row(
        "materials.roughness",
        "[0.02, 0.5]",
        "L77: `Roughness` `np.random.uniform(0, 0.5)`",
    ),
    row(
        "materials.metallic",
        "[0.0, 0.5]",
        "L80-82: T-LESS targets `Metallic` `np.random.uniform(0, 0.5)`",
    ),
    row(
        "scene.camera_distance",
        "[650.0, 940.0]",
        "L119-123: `shell(center=[0, 0, 0], radius_min=0.65, radius_max=0.94, ...)`",
    ),
    row(
        "scene.roll_deg",
        "[-180.0, 180.0]",
        "L127: `inplane_rot=np.random.uniform(-3.14159, 3.14159)`",
    ),
    row(
        "scene.poi_objects",
        "15",
        "L125: `np.random.choice(sampled_target_bop_objs, size=15, replace=False)`",
    ),
    row(
        "scene.placement_box_mm",
        "[200.0, 300.0]",
        "L53-57: the ycbv script's box",
    ),
    row(
        "lights.intensity",
        "[0.0, 0.0]",
        "no key light: only the ceiling and the point light (L41-47)",
    ),
];

const LM_UPRIGHT: [RecipeRow; 16] = [
    row("counts.objects_per_scene", "[15, 15]", "L64: `np.random.choice(target_bop_objs, size=15, replace=False)`"),
    row("counts.distractors_per_scene", "[9, 9]", "L65-67: 3 T-LESS, 3 YCB-V and 3 TYO-L distractors"),
    row("scene.placement", "\"upright\"", "L100-110: `sample_poses_on_surface(...)` with `sample_initial_pose` (upright, random yaw), no physics"),
    row("scene.placement_box_mm", "[400.0, 400.0]", "L100-103: `upper_region(..., face_sample_range=[0.4, 0.6])` of the 4 m floor"),
    row("scene.room.size_mm", "4000.0", "L32-36: floor and walls `scale=[2, 2, 1]` (4 m)"),
    row("scene.room.ceiling.strength", "[3.0, 6.0]", "L80: `emission_strength=np.random.uniform(3, 6)`"),
    row("scene.room.ceiling.colour", "[0.5, 1.0]", "L81: `emission_color=np.random.uniform([0.5, 0.5, 0.5, 1.0], [1.0, 1.0, 1.0, 1.0])`"),
    row("scene.room.point_light.energy", "[200.0, 200.0]", "L44-45: `light_point.set_energy(200)`"),
    row("materials.roughness", "[0.02, 1.0]", "L75: `Roughness` `np.random.uniform(0, 1.0)`"),
    row("materials.metallic", "[0.0, 0.0]", "not set: the Principled BSDF's default 0"),
    row("scene.camera_distance", "[350.0, 1500.0]", "L118-122: `shell(center=[0, 0, 0], radius_min=0.35, radius_max=1.5, ...)`"),
    row("scene.roll_deg", "[-45.0, 45.0]", "L126: `inplane_rot=np.random.uniform(-0.7854, 0.7854)`"),
    row("scene.poi_objects", "10", "L124: `np.random.choice(sampled_target_bop_objs, size=10, replace=False)`"),
    row("scene.elevation_deg", "[5.0, 89.0]", "L118-122: `elevation_min=5, elevation_max=89`"),
    row("scene.min_view_distance", "300.0", "L131: `perform_obstacle_in_view_check(cam2world_matrix, {\"min\": 0.3}, bop_bvh_tree)`"),
    row("lights.intensity", "[0.0, 0.0]", "no key light: only the ceiling and the point light (L39-45)"),
];

const LM_CAMERA: [RecipeRow; 3] = [
    row("counts.views_per_scene", "25", "L115-116: `while cam_poses < 25:`"),
    row("scene.room.point_light.colour", "[0.5, 1.0]", "L83: `light_point.set_color(np.random.uniform([0.5, 0.5, 0.5], [1, 1, 1]))`"),
    row("scene.room.point_light.shell_mm", "[1000.0, 1500.0]", "L84-86: `shell(center=[0, 0, 0], radius_min=1, radius_max=1.5, elevation_min=5, elevation_max=89)`"),
];

impl Recipe {
    pub const ALL: [Recipe; 3] = [Recipe::BopYcbv, Recipe::BopTless, Recipe::BopLmUpright];

    pub const fn name(self) -> &'static str {
        match self {
            Recipe::BopYcbv => "bop_ycbv",
            Recipe::BopTless => "bop_tless",
            Recipe::BopLmUpright => "bop_lm_upright",
        }
    }

    /// The BlenderProc script it reproduces.
    pub const fn script(self) -> &'static str {
        match self {
            Recipe::BopYcbv => "main_ycbv_random.py",
            Recipe::BopTless => "main_tless_random.py",
            Recipe::BopLmUpright => "main_lm_upright.py",
        }
    }

    /// Every preset value, in the order of docs/recipes.md.
    pub fn rows(self) -> Vec<RecipeRow> {
        match self {
            Recipe::BopYcbv => [&YCBV[..], &DROP_ROOM, &CAMERA].concat(),
            Recipe::BopTless => [&TLESS[..], &DROP_ROOM, &CAMERA].concat(),
            Recipe::BopLmUpright => [&LM_UPRIGHT[..], &LM_CAMERA].concat(),
        }
    }

    fn from_name(name: &str) -> Option<Recipe> {
        Recipe::ALL.into_iter().find(|r| r.name() == name)
    }
}

/// Writes the recipe named at `scene.recipe` into `spec` (a spec's JSON) beneath the fields it gives
/// (`counts.distractors_per_scene` only when the spec lists `distractors`).
/// Returns `Err((path, message))` for a name that is no recipe; a spec without a recipe is left alone.
pub fn expand(spec: &mut Value) -> Result<(), (String, String)> {
    let Some(name) = spec.pointer("/scene/recipe").filter(|v| !v.is_null()) else {
        return Ok(());
    };
    let Some(recipe) = name.as_str().and_then(Recipe::from_name) else {
        let names: Vec<&str> = Recipe::ALL.iter().map(|r| r.name()).collect();
        return Err((
            "scene.recipe".into(),
            format!(
                "unknown recipe {name}; expected one of {}",
                names.join(", ")
            ),
        ));
    };
    // Distractors per scene only where the spec lists distractors to draw them from.
    let has_distractors = spec
        .get("distractors")
        .and_then(Value::as_array)
        .is_some_and(|d| !d.is_empty());
    for r in recipe.rows() {
        if r.field == "counts.distractors_per_scene" && !has_distractors {
            continue;
        }
        let value: Value = serde_json::from_str(r.value).expect("recipe values are JSON");
        set_if_absent(spec, r.field, value);
    }
    Ok(())
}

/// Sets the dotted `path` of `v` to `value` unless the spec gives it (objects on the way are made;
/// a non-object on the way is left for the spec's reader to reject).
fn set_if_absent(v: &mut Value, path: &str, value: Value) {
    let mut at = v;
    let mut parts = path.split('.').peekable();
    while let Some(key) = parts.next() {
        let Some(map) = at.as_object_mut() else {
            return;
        };
        if parts.peek().is_none() {
            map.entry(key.to_string()).or_insert(value);
            return;
        }
        at = map
            .entry(key.to_string())
            .or_insert_with(|| Value::Object(Default::default()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// docs/recipes.md: one table per recipe under a heading naming it, rows `| field | value |
    /// source |` with code spans around field and value.
    fn doc_rows(recipe: Recipe) -> Vec<(String, Value, String)> {
        let doc = include_str!("../../../docs/recipes.md");
        let heading = format!("### `{}`", recipe.name());
        let start = doc.find(&heading).expect("a heading per recipe");
        doc[start..]
            .lines()
            .skip(1)
            .skip_while(|l| !l.starts_with('|'))
            .take_while(|l| l.starts_with('|'))
            .skip(2)
            .map(|l| {
                let cells: Vec<&str> = l.trim_matches('|').splitn(3, " | ").collect();
                let unquote = |s: &str| s.trim().trim_matches('`').to_string();
                (
                    unquote(cells[0]),
                    serde_json::from_str(&unquote(cells[1])).unwrap(),
                    cells[2].trim().to_string(),
                )
            })
            .collect()
    }

    #[test]
    fn the_recipe_tables_in_the_docs_equal_the_presets() {
        for recipe in Recipe::ALL {
            let code: Vec<(String, Value, String)> = recipe
                .rows()
                .iter()
                .map(|r| {
                    (
                        r.field.to_string(),
                        serde_json::from_str(r.value).unwrap(),
                        r.source.to_string(),
                    )
                })
                .collect();
            assert_eq!(doc_rows(recipe), code, "{}", recipe.name());
        }
    }

    #[test]
    fn a_recipe_fills_what_the_spec_leaves_out_and_nothing_else() {
        let mut spec: Value = serde_json::from_str(
            r#"{"objects": [{"builtin": "mug"}], "camera": {"preset": "lm"},
                "counts": {"images": 4, "views_per_scene": 5},
                "scene": {"recipe": "bop_ycbv", "physics": {"substeps": 10}}}"#,
        )
        .unwrap();
        let before = spec.clone();
        expand(&mut spec).unwrap();
        assert_eq!(spec["counts"]["views_per_scene"], 5);
        assert_eq!(
            spec["counts"]["objects_per_scene"],
            serde_json::json!([21, 21])
        );
        assert_eq!(spec["scene"]["physics"]["substeps"], 10);
        assert_eq!(spec["scene"]["physics"]["solver_iterations"], 25);
        assert_eq!(spec["scene"]["placement"], "drop");
        assert_eq!(spec["objects"], before["objects"]);
        assert_eq!(spec["camera"], before["camera"]);
        // Expanding again changes nothing.
        let once = spec.clone();
        expand(&mut spec).unwrap();
        assert_eq!(spec, once);
        // `null` is no recipe (the schema allows it).
        let mut none = serde_json::json!({"scene": {"recipe": null}});
        expand(&mut none).unwrap();
        assert_eq!(none, serde_json::json!({"scene": {"recipe": null}}));
        let mut bad = serde_json::json!({"scene": {"recipe": "bop_nope"}});
        assert_eq!(expand(&mut bad).unwrap_err().0, "scene.recipe");
    }
}
