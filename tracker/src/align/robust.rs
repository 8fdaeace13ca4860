//! The robust cost: Barron's general loss at α = 0 (Cauchy/Lorentzian), scaled so that it is quadratic near zero.
//!
//! # Contract
//! Barron (CVPR 2019), eq. 1 at α = 0: `ρ_B(x; c) = log(½(x/c)² + 1)` for a residual *norm* `x`. We evaluate it on the
//! squared norm `s = x²` and scale it by `2c²`:
//!
//! `ρ(s) = 2c²·log(1 + s/(2c²))`, `ρ'(s) = dρ/ds = 1/(1 + s/(2c²))`.
//!
//! The scale factor `2c²` does not move the minimum; it makes `ρ(s) ≈ s` for `s ≪ c²`, so that a robust term and a
//! plain least-squares term of the same residual weigh the same near convergence (this is what makes the relative
//! weight of features and depth meaningful). `ρ'` is the IRLS weight `1/(1 + s/(2c²))` of PixLoc, with `s` the
//! *squared* norm — checked against Barron's formula in the tests below. `c` is in the residual's units.

/// `ρ(s)` for squared residual norm `s` and scale `c` (see the module contract).
#[inline]
pub fn barron0(s: f64, c: f64) -> f64 {
    let c2 = 2.0 * c * c;
    c2 * (s / c2).ln_1p()
}

/// `ρ'(s) = 1/(1 + s/(2c²))`, the IRLS weight.
#[inline]
pub fn barron0_weight(s: f64, c: f64) -> f64 {
    1.0 / (1.0 + s / (2.0 * c * c))
}

/// Barron's general loss at shape `alpha` with the same scaling (`ρ(s) ≈ s` near 0): with `b = |α − 2|`,
/// `ρ(s) = 2c²·(b/α)·((1 + s/(b c²))^{α/2} − 1)`, `ρ'(s) = (1 + s/(b c²))^{α/2 − 1}`; `alpha = 0` is
/// [`barron0`] exactly. `α < 0` redescends: at `α = −2` (Geman–McClure) a residual of 10 c pulls about 13× less
/// than at `α = 0`, where the influence `ρ'(s)·x` of a gross outlier decays only like `2c²/x`.
#[inline]
pub fn barron(s: f64, c: f64, alpha: f64) -> f64 {
    if alpha == 0.0 {
        return barron0(s, c);
    }
    let b = (alpha - 2.0).abs();
    2.0 * c * c * (b / alpha) * ((s / (b * c * c)).ln_1p() * (alpha / 2.0)).exp_m1()
}

/// `ρ'(s)` of [`barron`], the IRLS weight.
#[inline]
pub fn barron_weight(s: f64, c: f64, alpha: f64) -> f64 {
    if alpha == 0.0 {
        return barron0_weight(s, c);
    }
    let b = (alpha - 2.0).abs();
    ((s / (b * c * c)).ln_1p() * (alpha / 2.0 - 1.0)).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_general_loss_matches_barrons_formula_its_derivative_and_the_alpha_0_case() {
        for &alpha in &[-2.0, -1.0, 1.0] {
            for &c in &[0.1, 1.0] {
                for &x in &[0.0, 0.01, 0.1, 0.5, 2.0, 10.0] {
                    let s: f64 = x * x;
                    let b = (alpha - 2.0f64).abs();
                    let barron_eq1 = b / alpha * (((x / c) * (x / c) / b + 1.0).powf(alpha / 2.0) - 1.0);
                    assert!((barron(s, c, alpha) - 2.0 * c * c * barron_eq1).abs() < 1e-12 * (1.0 + s));
                    let h = 1e-7 * (c * c + s);
                    let lo = (s - h).max(0.0);
                    let num = (barron(s + h, c, alpha) - barron(lo, c, alpha)) / (s + h - lo);
                    let w = barron_weight(s, c, alpha);
                    assert!((num - w).abs() < 1e-5 * w, "α={alpha} c={c} x={x}: {num} vs {w}");
                }
            }
        }
        for &s in &[0.0, 1e-4, 0.3, 4.0] {
            assert_eq!(barron(s, 0.1, 0.0), barron0(s, 0.1));
            assert_eq!(barron_weight(s, 0.1, 0.0), barron0_weight(s, 0.1));
        }
        // A residual of 10 c: Geman–McClure pulls about 13× less than Cauchy.
        let (s, c) = (1.0, 0.1);
        let ratio = barron_weight(s, c, 0.0) / barron_weight(s, c, -2.0);
        assert!((12.0..14.0).contains(&ratio), "{ratio}");
    }

    #[test]
    fn matches_barron_formula_and_its_derivative() {
        for &c in &[0.1, 1.0, 3.0] {
            for &x in &[0.0, 0.01, 0.1, 0.5, 2.0, 10.0] {
                let s: f64 = x * x;
                // Barron eq. 1, α → 0 limit, times 2c².
                let barron = ((0.5 * (x / c) * (x / c)) + 1.0).ln();
                assert!((barron0(s, c) - 2.0 * c * c * barron).abs() < 1e-12);
                // Central difference (one-sided at s = 0), step relative to the curvature scale c² + s.
                let h = 1e-7 * (c * c + s);
                let lo = (s - h).max(0.0);
                let num = (barron0(s + h, c) - barron0(lo, c)) / (s + h - lo);
                let w = barron0_weight(s, c);
                assert!((num - w).abs() < 1e-5 * w, "c={c} x={x}: {num} vs {w}");
            }
        }
    }

    #[test]
    fn quadratic_near_zero_and_downweights_outliers() {
        let c = 0.1;
        assert!((barron0(1e-6, c) - 1e-6).abs() < 1e-9);
        assert!(barron0_weight(0.0, c) == 1.0);
        assert!((barron0_weight(2.0 * c * c, c) - 0.5).abs() < 1e-15);
        assert!(barron0_weight(4.0, c) < 0.01);
    }
}
