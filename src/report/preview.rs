//! The preview of one labelled image: each instance's mask outlines (visible mask solid, full silhouette
//! dotted, one colour per instance) and its keypoints at their projections, coloured by visibility
//! (V = 1 green, self-occluded V_ex = 1 / V_in = 0 orange, externally hidden V_ex = 0 / V_in = 1 red,
//! neither grey) or by importance (visible ones from dark blue to yellow), selected ones drawn larger
//! with a white rim; with a legend. The image is enlarged (`zoom`) so that hundreds of keypoints stay legible.

use super::canvas::RgbCanvas;

/// What the keypoint colours show.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PreviewColour {
    #[default]
    Visibility,
    Importance,
}

/// One instance to draw.
pub struct PreviewInstance<'a> {
    pub label: String,
    pub mask: Option<&'a [u8]>,
    pub mask_visib: Option<&'a [u8]>,
    /// Keypoint projections (pixels, continuous) and their labels, in card order.
    pub uv: &'a [[f32; 2]],
    pub v_ex: &'a [u8],
    pub v_in: &'a [u8],
    pub importance: &'a [f32],
    pub selected: &'a [i32],
}

const VISIBLE: [u8; 3] = [40, 210, 70];
const SELF_OCCLUDED: [u8; 3] = [255, 150, 20];
const EXTERNAL: [u8; 3] = [230, 40, 40];
const HIDDEN: [u8; 3] = [140, 140, 140];
const SELECTED: [u8; 3] = [255, 255, 255];
const INSTANCE_COLOURS: [[u8; 3]; 6] = [
    [0, 200, 255],
    [255, 0, 200],
    [255, 230, 0],
    [120, 120, 255],
    [0, 255, 170],
    [255, 120, 120],
];

/// A dark-blue to yellow ramp of `t` in [0, 1].
fn ramp(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let stops = [
        [40.0, 30.0, 120.0],
        [30.0, 150.0, 140.0],
        [250.0, 230.0, 30.0],
    ];
    let (a, b, s) = if t < 0.5 {
        (stops[0], stops[1], t * 2.0)
    } else {
        (stops[1], stops[2], t * 2.0 - 1.0)
    };
    [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * s).round() as u8)
}

/// The colour of a keypoint (see the module doc).
pub fn keypoint_colour(
    mode: PreviewColour,
    v_ex: u8,
    v_in: u8,
    importance: f32,
    max_imp: f32,
) -> [u8; 3] {
    match (mode, v_ex != 0, v_in != 0) {
        (PreviewColour::Importance, true, true) => {
            ramp(importance / max_imp.max(f32::MIN_POSITIVE))
        }
        (_, true, true) => VISIBLE,
        (_, true, false) => SELF_OCCLUDED,
        (_, false, true) => EXTERNAL,
        (_, false, false) => HIDDEN,
    }
}

/// Nearest-neighbour enlargement of a mask by `zoom`.
fn zoom_mask(mask: &[u8], width: u32, height: u32, zoom: u32) -> Vec<u8> {
    let (w, z) = (width as usize, zoom as usize);
    let mut out = Vec::with_capacity(mask.len() * z * z);
    for y in 0..height as usize * z {
        let row = &mask[(y / z) * w..(y / z + 1) * w];
        out.extend(row.iter().flat_map(|&v| std::iter::repeat_n(v, z)));
    }
    out
}

/// Draws the preview over `background`, enlarged `zoom` times (1 to 8) so that dense keypoints stay
/// legible, and darkened a little so the marks stand out. Keypoints are small discs; selected ones are
/// larger discs with a white rim.
pub fn draw_preview(
    background: RgbCanvas,
    instances: &[PreviewInstance],
    mode: PreviewColour,
    zoom: u32,
) -> RgbCanvas {
    let zoom = zoom.clamp(1, 8);
    let (w0, h0) = (background.width, background.height);
    let mut canvas = RgbCanvas::filled(w0 * zoom, h0 * zoom, [0, 0, 0]);
    let cw = canvas.width as usize;
    for (y, row) in canvas.data.chunks_exact_mut(cw * 3).enumerate() {
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            let s = ((y / zoom as usize) * w0 as usize + x / zoom as usize) * 3;
            for (d, &b) in px.iter_mut().zip(&background.data[s..s + 3]) {
                *d = (b as u16 * 3 / 4) as u8;
            }
        }
    }
    for (k, inst) in instances.iter().enumerate() {
        let c = INSTANCE_COLOURS[k % INSTANCE_COLOURS.len()];
        if let Some(m) = inst.mask {
            canvas.outline(&zoom_mask(m, w0, h0, zoom), c, true);
        }
        if let Some(m) = inst.mask_visib {
            canvas.outline(&zoom_mask(m, w0, h0, zoom), c, false);
        }
    }
    let zf = zoom as f64;
    let r = 0.5 + 0.4 * zf;
    for inst in instances {
        let max_imp = inst.importance.iter().copied().fold(0f32, f32::max);
        let mut selected = vec![false; inst.uv.len()];
        for &s in inst.selected {
            if let Some(flag) = selected.get_mut(s as usize) {
                *flag = true;
            }
        }
        // Hidden ones first so the visible ones are on top; selected ones last.
        let mut order: Vec<usize> = (0..inst.uv.len()).collect();
        order.sort_by_key(|&i| (selected[i], inst.v_ex[i] & inst.v_in[i], i));
        for i in order {
            let [u, v] = inst.uv[i];
            let (u, v) = (u as f64 * zf, v as f64 * zf);
            let c = keypoint_colour(
                mode,
                inst.v_ex[i],
                inst.v_in[i],
                inst.importance[i],
                max_imp,
            );
            if selected[i] {
                canvas.disc(u, v, 1.6 * r, SELECTED);
                canvas.disc(u, v, 1.6 * r - 1.0, c);
            } else {
                canvas.disc(u, v, r, c);
            }
        }
    }
    let scale = if canvas.width >= 480 { 2 } else { 1 };
    // Legend.
    let mut entries: Vec<(Option<[u8; 3]>, bool, String)> = match mode {
        PreviewColour::Visibility => vec![
            (Some(VISIBLE), false, "visible (v=1)".into()),
            (Some(SELF_OCCLUDED), false, "self-occluded (v_in=0)".into()),
            (Some(EXTERNAL), false, "hidden outside mask (v_ex=0)".into()),
            (Some(HIDDEN), false, "v_ex=0, v_in=0".into()),
        ],
        PreviewColour::Importance => vec![
            (Some(ramp(1.0)), false, "high importance".into()),
            (Some(ramp(0.0)), false, "low importance".into()),
            (Some(HIDDEN), false, "not visible".into()),
        ],
    };
    entries.push((Some(VISIBLE), true, "selected (white rim)".into()));
    for (k, inst) in instances.iter().enumerate() {
        entries.push((
            Some(INSTANCE_COLOURS[k % INSTANCE_COLOURS.len()]),
            false,
            format!("mask {}", inst.label),
        ));
    }
    let line = 7 * scale;
    let width = entries
        .iter()
        .map(|e| RgbCanvas::text_width(&e.2, scale))
        .max()
        .unwrap_or(0)
        + 10 * scale;
    let height = entries.len() as i64 * line + 2 * scale;
    for y in 0..height {
        for x in 0..width + 4 * scale {
            canvas.blend(x, y, [0, 0, 0], 0.6);
        }
    }
    for (n, (c, ring, text)) in entries.iter().enumerate() {
        let y = scale + n as i64 * line;
        let (cu, cv) = ((3 * scale) as f64, (y + 2 * scale) as f64 + 0.5);
        match (c, ring) {
            (Some(c), true) => {
                canvas.disc(cu, cv, 2.0 * scale as f64, SELECTED);
                canvas.disc(cu, cv, 2.0 * scale as f64 - 1.0, *c);
            }
            (Some(c), _) => canvas.disc(cu, cv, 1.5 * scale as f64, *c),
            _ => {}
        }
        canvas.text(7 * scale, y, text, scale, [240, 240, 240]);
    }
    canvas
}
