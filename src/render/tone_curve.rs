//! From linear radiance to display bytes on the CPU, for the path-traced mode: the raster mode's ACES
//! fit (Narkowicz 2015, `aces` in `shaders/pbr.wgsl`, at its exposure of 1) or Blender's "Standard"
//! view (the plain sRGB transfer, clipped), then the sRGB encoding its render target applies
//! ([`crate::render::mip_chain::linear_to_srgb`]).

/// The curve a view is shown with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ToneCurve {
    #[default]
    Aces,
    Standard,
}

/// Narkowicz's ACES fit, clamped to [0, 1]: the raster mode's `aces`.
pub fn aces(x: f32) -> f32 {
    let (a, b, c, d, e) = (2.51, 0.03, 2.43, 0.59, 0.14);
    ((x * (a * x + b)) / (x * (c * x + d) + e)).clamp(0.0, 1.0)
}

/// The display-linear value of radiance `x` under `curve`, in [0, 1].
pub fn display_linear(curve: ToneCurve, x: f32) -> f32 {
    match curve {
        ToneCurve::Aces => aces(x.max(0.0)),
        ToneCurve::Standard => x.clamp(0.0, 1.0),
    }
}

/// The sRGB code value of radiance `x` under `curve`.
pub fn to_byte(curve: ToneCurve, x: f32) -> u8 {
    crate::render::mip_chain::linear_to_srgb(display_linear(curve, x))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_curves_have_their_known_values() {
        // The ACES fit: 0 -> 0, 0.18 (mid grey) -> 0.267, saturating towards 1.
        assert_eq!(aces(0.0), 0.0);
        assert!((aces(0.18) - 0.2669).abs() < 1e-3, "{}", aces(0.18));
        assert_eq!(aces(100.0), 1.0);
        assert_eq!(display_linear(ToneCurve::Standard, 2.0), 1.0);
        assert_eq!(display_linear(ToneCurve::Standard, 0.25), 0.25);
        // Through the sRGB transfer: 0.5 linear is code 188, ACES mid grey code 141.
        assert_eq!(to_byte(ToneCurve::Standard, 0.5), 188);
        assert_eq!(to_byte(ToneCurve::Aces, 0.18), 141);
    }
}
