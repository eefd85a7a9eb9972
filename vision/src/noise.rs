//! Deterministic hash noise for the procedural environments (no state, no allocation).

/// SplitMix64 finaliser: a well-mixed 64-bit hash of `x`.
#[inline]
pub(crate) fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Hash of a lattice point.
#[inline]
pub(crate) fn hash2(seed: u64, x: i64, y: i64) -> u64 {
    mix(seed
        ^ mix((x as u64).wrapping_mul(0x6C8E_9CF5_7093_2BD5)
            ^ (y as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93)))
}

/// A uniform number in `[0, 1)` from a hash.
#[inline]
pub(crate) fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Value noise in `[0, 1]` with lattice spacing 1 and smoothstep interpolation
/// (its gradient is at most 1.5 per unit).
#[inline]
pub(crate) fn value(seed: u64, x: f64, y: f64) -> f64 {
    let (xf, yf) = (x.floor(), y.floor());
    let (xi, yi) = (xf as i64, yf as i64);
    let (tx, ty) = (x - xf, y - yf);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let a = unit(hash2(seed, xi, yi));
    let b = unit(hash2(seed, xi + 1, yi));
    let c = unit(hash2(seed, xi, yi + 1));
    let d = unit(hash2(seed, xi + 1, yi + 1));
    let top = a + (b - a) * sx;
    let bottom = c + (d - c) * sx;
    top + (bottom - top) * sy
}

/// Fractal sum of `octaves` value-noise layers starting at `wavelength` metres, each half the
/// wavelength and `gain` times the amplitude of the previous; normalised to `[0, 1]`.
pub(crate) fn fbm(seed: u64, x: f64, y: f64, wavelength: f64, octaves: u32, gain: f64) -> f64 {
    let mut sum = 0.0;
    let mut norm = 0.0;
    let mut amp = 1.0;
    let mut freq = 1.0 / wavelength;
    for o in 0..octaves {
        sum += amp
            * value(
                seed.wrapping_add(u64::from(o) * 0x51_7CC1),
                x * freq,
                y * freq,
            );
        norm += amp;
        amp *= gain;
        freq *= 2.0;
    }
    sum / norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_noise_stays_in_the_unit_interval_and_is_deterministic() {
        for i in 0..2000 {
            let (x, y) = (f64::from(i) * 0.173 - 50.0, f64::from(i) * -0.291 + 7.0);
            let v = value(42, x, y);
            assert!((0.0..=1.0).contains(&v), "value({x}, {y}) = {v}");
            assert_eq!(v, value(42, x, y));
        }
        assert_ne!(value(1, 0.5, 0.5), value(2, 0.5, 0.5));
    }

    #[test]
    fn value_noise_is_continuous_across_lattice_lines() {
        let a = value(7, 3.0 - 1e-9, 2.5);
        let b = value(7, 3.0 + 1e-9, 2.5);
        assert!((a - b).abs() < 1e-6);
    }
}
