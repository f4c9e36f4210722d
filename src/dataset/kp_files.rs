//! Per-image keypoint label files: `kp/{im_id:06}.npz` and the entries of `scene_kp_info.json`
//! (DESIGN section 5).

use crate::labels::{InstanceLabels, SymmetryChoice};
use crate::util::npz::{write_npz, Array};
use serde::Serialize;

/// One instance's entry in `scene_kp_info.json`.
#[derive(Debug, Clone, Serialize)]
#[allow(non_snake_case)] // field names are BOP's JSON keys
pub struct KpInfo {
    pub gt_id: usize,
    pub obj_id: u32,
    pub n_ex: usize,
    pub n_in: usize,
    pub n_vis: usize,
    pub fallback: bool,
    pub symmetry: SymmetryChoice,
    pub cam_R_m2c_canon: [f64; 9],
    pub cam_t_m2c_canon: [f64; 3],
}

/// The npz of one image: arrays of shape (instances, N) `v_ex`, `v_in`, `v` (u8), `importance` (f32);
/// `uv` (f32, (instances, N, 2)); `selected` (i32, (instances, N')); `fallback` (u8); `gt_ids` (i32).
/// All instances of an image must have the same N (pad-free by construction: one card size per dataset).
pub fn image_kp_npz(labels: &[&InstanceLabels], gt_ids: &[i32], n: usize) -> Vec<u8> {
    let m = labels.len();
    let n_sel = n / 2;
    let cat_u8 = |f: &dyn Fn(&InstanceLabels) -> &Vec<u8>| -> Vec<u8> {
        labels.iter().flat_map(|l| f(l).iter().copied()).collect()
    };
    let v_ex = Array::from_u8(&[m, n], &cat_u8(&|l| &l.v_ex));
    let v_in = Array::from_u8(&[m, n], &cat_u8(&|l| &l.v_in));
    let v = Array::from_u8(&[m, n], &cat_u8(&|l| &l.v));
    let imp: Vec<f32> = labels
        .iter()
        .flat_map(|l| l.importance.iter().copied())
        .collect();
    let importance = Array::from_f32(&[m, n], &imp);
    let uv: Vec<f32> = labels
        .iter()
        .flat_map(|l| l.uv.iter().flat_map(|p| *p))
        .collect();
    let uv = Array::from_f32(&[m, n, 2], &uv);
    let sel: Vec<i32> = labels
        .iter()
        .flat_map(|l| l.selected.iter().copied())
        .collect();
    let selected = Array::from_i32(&[m, n_sel], &sel);
    let fb: Vec<u8> = labels.iter().map(|l| l.fallback as u8).collect();
    let fallback = Array::from_u8(&[m], &fb);
    let gt = Array::from_i32(&[m], gt_ids);
    write_npz(&[
        ("v_ex", &v_ex),
        ("v_in", &v_in),
        ("v", &v),
        ("importance", &importance),
        ("uv", &uv),
        ("selected", &selected),
        ("fallback", &fallback),
        ("gt_ids", &gt),
    ])
}

impl KpInfo {
    pub fn new(gt_id: usize, obj_id: u32, l: &InstanceLabels) -> KpInfo {
        KpInfo {
            gt_id,
            obj_id,
            n_ex: l.n_ex,
            n_in: l.n_in,
            n_vis: l.n_vis,
            fallback: l.fallback,
            symmetry: l.canonical.choice,
            cam_R_m2c_canon: l.canonical.pose.r_row_major(),
            cam_t_m2c_canon: l.canonical.pose.t.to_array(),
        }
    }
}
