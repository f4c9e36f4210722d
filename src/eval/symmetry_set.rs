//! bop_toolkit's symmetry transformations of an object (`misc.get_symmetry_transformations`).

use crate::geometry::{Pose, Symmetries};
use glam::DMat3;
use std::f64::consts::PI;

/// BOP19's `max_sym_disc_step`: the farthest vertex from a continuous symmetry's axis travels at most
/// this fraction of the diameter between consecutive discretised rotations.
pub const BOP19_MAX_SYM_DISC_STEP: f64 = 0.01;

/// The symmetry transformations `S` (model frame: `x' = S_R x + S_t`, mm) that MSSD and MSPD take the
/// minimum over, in bop_toolkit's order: the identity and the discrete symmetries, each combined with
/// every discretised rotation of the continuous symmetries when there are any
/// (`S = C D`: `R = C_R D_R`, `t = C_R D_t + C_t`). A continuous symmetry becomes
/// `ceil(π / max_sym_disc_step)` rotations by multiples of `2π / n` about its axis through its offset;
/// two continuous symmetries give the union of their rotations, not their products, as bop_toolkit
/// does.
pub fn symmetry_transformations(sym: &Symmetries, max_sym_disc_step: f64) -> Vec<Pose> {
    let mut discrete = vec![Pose::new(DMat3::IDENTITY, glam::DVec3::ZERO)];
    discrete.extend(sym.discrete.iter().map(|d| d.as_pose()));
    let steps = (PI / max_sym_disc_step).ceil() as usize;
    let continuous: Vec<Pose> = sym
        .continuous
        .iter()
        .flat_map(|c| (0..steps).map(move |i| c.at_angle(i as f64 * 2.0 * PI / steps as f64)))
        .map(|d| d.as_pose())
        .collect();
    if continuous.is_empty() {
        return discrete;
    }
    discrete
        .iter()
        .flat_map(|d| continuous.iter().map(move |c| c.compose(d)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{ContinuousSymmetry, DiscreteSymmetry};
    use glam::DVec3;

    /// A cylinder's set at BOP19's step: 315 rotations about its axis, the first the identity, each
    /// step 2π/315 apart; a half turn about x doubles it, the second half flipped.
    #[test]
    fn a_cylinder_with_a_flip_gives_twice_the_discretised_turns() {
        let sym = Symmetries {
            discrete: vec![DiscreteSymmetry {
                r: DMat3::from_axis_angle(DVec3::X, PI),
                t: DVec3::ZERO,
            }],
            continuous: vec![ContinuousSymmetry {
                axis: DVec3::Z,
                offset: DVec3::new(0.0, 0.0, 5.0),
            }],
        };
        let set = symmetry_transformations(&sym, BOP19_MAX_SYM_DISC_STEP);
        assert_eq!(set.len(), 2 * 315);
        assert!((set[0].r - DMat3::IDENTITY).abs_diff_eq(DMat3::ZERO, 1e-12));
        let step = set[1].r * DVec3::X;
        assert!((step.y.atan2(step.x) - 2.0 * PI / 315.0).abs() < 1e-12);
        // The flip maps z = 5 to z = -5; the turns about the axis through (0, 0, 5) keep z.
        let p = set[315].apply(DVec3::new(1.0, 0.0, 5.0));
        assert!((p - DVec3::new(1.0, 0.0, -5.0)).length() < 1e-9, "{p}");
    }

    #[test]
    fn no_symmetry_is_the_identity_alone() {
        let set = symmetry_transformations(&Symmetries::none(), BOP19_MAX_SYM_DISC_STEP);
        assert_eq!(set.len(), 1);
        assert_eq!(set[0].t, DVec3::ZERO);
    }
}
