//! `preview`: draws one labelled image of a BOP dataset (see [`crate::report::preview`]) from its files:
//! `rgb/` (PNG or JPEG) or, without it, the depth image shaded; `mask/`, `mask_visib/` and `kp/`.

use crate::commands::error::{write_file, CommandError, Result};
use crate::dataset::bop::{read_scene_gt, DatasetCamera};
use crate::dataset::depth_png::read_depth_png;
use crate::dataset::mask_png::read_mask_png;
use crate::report::canvas::RgbCanvas;
use crate::report::preview::{draw_preview, PreviewColour, PreviewInstance};
use crate::util::image_file::read_rgba;
use crate::util::npz::{read_npz, NpyError};
use std::path::{Path, PathBuf};

/// Options of `preview`.
#[derive(Debug, Clone)]
pub struct PreviewOptions {
    pub root: PathBuf,
    pub split: String,
    pub scene: u32,
    pub image: u32,
    pub colour: PreviewColour,
    /// Enlargement factor of the drawing (1 to 8).
    pub zoom: u32,
    pub out: PathBuf,
}

/// The image's RGB, from `rgb/{im}.png` or `.jpg`, if present.
fn read_rgb(scene_dir: &Path, im: u32) -> Result<Option<RgbCanvas>> {
    for ext in ["png", "jpg"] {
        let path = scene_dir.join("rgb").join(format!("{im:06}.{ext}"));
        if path.exists() {
            let img = read_rgba(&path).map_err(CommandError::invalid)?;
            return Ok(Some(RgbCanvas::from_rgba(&img)));
        }
    }
    Ok(None)
}

/// The depth image shaded (near bright, far dark, missing black).
fn shade_depth(z: &[f32], width: u32, height: u32) -> RgbCanvas {
    let valid = z.iter().copied().filter(|&v| v > 0.0);
    let (lo, hi) = valid.fold((f32::MAX, 0f32), |(a, b), v| (a.min(v), b.max(v)));
    let span = (hi - lo).max(1.0);
    let data = z
        .iter()
        .flat_map(|&v| {
            let g = if v > 0.0 {
                (235.0 - 175.0 * (v - lo) / span) as u8
            } else {
                0
            };
            [g, g, g]
        })
        .collect();
    RgbCanvas {
        width,
        height,
        data,
    }
}

/// Writes the preview PNG; returns the number of instances drawn.
pub fn write_preview(opts: &PreviewOptions) -> Result<usize> {
    let scene_dir = opts
        .root
        .join(&opts.split)
        .join(format!("{:06}", opts.scene));
    let gt_path = scene_dir.join("scene_gt.json");
    let gt = read_scene_gt(&gt_path)?;
    let insts = gt.get(&opts.image).ok_or_else(|| {
        CommandError::invalid(format!("{}: no image {}", gt_path.display(), opts.image))
    })?;
    let kp_path = scene_dir.join("kp").join(format!("{:06}.npz", opts.image));
    // Every problem with the labels file, named with the file (and the array).
    let bad = |what: String| CommandError::invalid(format!("{}: {what}", kp_path.display()));
    let kp_bytes = std::fs::read(&kp_path).map_err(|e| {
        bad(format!(
            "no keypoint labels; run `vapo-synth label` (or `render-gt`) on this dataset first: {e}"
        ))
    })?;
    let kp = read_npz(&kp_bytes).map_err(|e| bad(e.to_string()))?;
    let get = |name: &str| {
        kp.get(name)
            .ok_or_else(|| bad(format!("no array `{name}`")))
    };
    let conv = |name: &'static str| move |e: NpyError| bad(format!("`{name}`: {e}"));
    let v_ex = get("v_ex")?.to_u8().map_err(conv("v_ex"))?;
    let v_in = get("v_in")?.to_u8().map_err(conv("v_in"))?;
    let uv_arr = get("uv")?;
    let uv: Vec<f32> = uv_arr.to_f32().map_err(conv("uv"))?;
    let importance = get("importance")?.to_f32().map_err(conv("importance"))?;
    let sel_arr = get("selected")?;
    let selected = sel_arr.to_i32().map_err(conv("selected"))?;
    let gt_ids = get("gt_ids")?.to_i32().map_err(conv("gt_ids"))?;
    let (m, n) = (uv_arr.shape[0], *uv_arr.shape.get(1).unwrap_or(&0));
    let n_sel = *sel_arr.shape.get(1).unwrap_or(&0);
    if gt_ids.len() != m || v_ex.len() != m * n || v_in.len() != m * n || importance.len() != m * n
    {
        return Err(bad("array shapes disagree".into()));
    }
    let uv: Vec<[f32; 2]> = uv.chunks_exact(2).map(|p| [p[0], p[1]]).collect();

    // Background and size.
    let background = match read_rgb(&scene_dir, opts.image)? {
        Some(c) => c,
        None => {
            let depth_path = scene_dir
                .join("depth")
                .join(format!("{:06}.png", opts.image));
            let cam_path = opts.root.join("camera.json");
            if depth_path.exists() {
                let cams =
                    crate::dataset::bop::read_scene_camera(&scene_dir.join("scene_camera.json"))?;
                let scale = cams.get(&opts.image).map_or(1.0, |c| c.depth_scale);
                let d = read_depth_png(&depth_path, scale)
                    .map_err(|e| CommandError::invalid(format!("{}: {e}", depth_path.display())))?;
                shade_depth(&d.mm, d.width, d.height)
            } else if cam_path.exists() {
                let c: DatasetCamera = crate::dataset::bop::read_dataset_camera(&cam_path)?;
                RgbCanvas::filled(c.width, c.height, [70, 70, 70])
            } else {
                return Err(CommandError::invalid(format!(
                    "{}: no rgb/ or depth/ image and no camera.json to size the preview",
                    scene_dir.display()
                )));
            }
        }
    };
    let (w, h) = (background.width, background.height);
    let mut masks = Vec::with_capacity(m);
    for &gt_id in &gt_ids {
        let mut pair = Vec::with_capacity(2);
        for kind in ["mask", "mask_visib"] {
            let p = crate::dataset::bop::mask_path(&scene_dir, kind, opts.image, gt_id as usize);
            pair.push(if p.exists() {
                let mask = read_mask_png(&p)
                    .map_err(|e| CommandError::invalid(format!("{}: {e}", p.display())))?;
                if (mask.width, mask.height) != (w, h) {
                    return Err(CommandError::invalid(format!(
                        "{}: is {}x{}, the image {w}x{h}",
                        p.display(),
                        mask.width,
                        mask.height
                    )));
                }
                Some(mask.data)
            } else {
                None
            });
        }
        masks.push(pair);
    }
    let instances: Vec<PreviewInstance> = (0..m)
        .map(|k| {
            let gt_id = gt_ids[k];
            let obj = insts.get(gt_id as usize).map_or(0, |g| g.obj_id);
            PreviewInstance {
                label: format!("{gt_id} (obj {obj})"),
                mask: masks[k][0].as_deref(),
                mask_visib: masks[k][1].as_deref(),
                uv: &uv[k * n..(k + 1) * n],
                v_ex: &v_ex[k * n..(k + 1) * n],
                v_in: &v_in[k * n..(k + 1) * n],
                importance: &importance[k * n..(k + 1) * n],
                selected: &selected[k * n_sel..(k + 1) * n_sel],
            }
        })
        .collect();
    let canvas = draw_preview(background, &instances, opts.colour, opts.zoom);
    write_file(&opts.out, &canvas.to_png())?;
    Ok(m)
}

/// `--colour` on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ColourArg {
    Visibility,
    Importance,
}

/// The arguments of `preview`.
#[derive(clap::Args, Debug)]
pub struct PreviewArgs {
    #[arg(long)]
    dataset: PathBuf,
    #[arg(long)]
    split: String,
    #[arg(long)]
    scene: u32,
    #[arg(long)]
    image: u32,
    /// Keypoint colours.
    #[arg(long, value_enum, default_value = "visibility")]
    colour: ColourArg,
    /// Enlargement of the drawing (1 to 8), so that dense keypoints stay legible.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=8))]
    zoom: u32,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `preview`.
pub fn run(a: PreviewArgs) -> Result<()> {
    let n = write_preview(&PreviewOptions {
        root: a.dataset,
        split: a.split,
        scene: a.scene,
        image: a.image,
        colour: match a.colour {
            ColourArg::Visibility => PreviewColour::Visibility,
            ColourArg::Importance => PreviewColour::Importance,
        },
        zoom: a.zoom,
        out: a.out.clone(),
    })?;
    eprintln!("drew {n} instances -> {}", a.out.display());
    Ok(())
}
