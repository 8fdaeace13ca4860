//! The damped Levenberg–Marquardt step.
//!
//! # Contract
//! Solves `(H + λ·diag(H)) δ = −g` for the 6×6 Gauss–Newton Hessian `H` and gradient `g` (tangent order (t, ω)).
//! The diagonal is floored at `1e-9·max(diag H)` (plus a tiny absolute floor) so that a direction without information
//! is damped rather than free. Cholesky first; if the damped matrix is not positive definite (or the result is not
//! finite), the diagonal shift is increased ×10 up to 6 times, then an SVD pseudo-inverse is used. The number of
//! fallbacks taken is returned so that diagnostics can show it.
//!
//! [`damped_step_with_nuisance`] solves the 7×7 system of the pose and one nuisance parameter (the features' range
//! offset) with the same damping, by eliminating the nuisance (Schur complement) and solving the 6×6 rest as above.

use nalgebra::{Matrix6, Vector6};

/// How the step was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolveMethod {
    /// Cholesky of the damped matrix succeeded directly.
    Cholesky,
    /// Cholesky succeeded after extra diagonal shifts.
    ShiftedCholesky,
    /// SVD pseudo-inverse (last resort).
    Svd,
}

/// The LM step `δ` for Hessian `h`, gradient `g` and damping `lambda`; `None` if even the SVD fails.
pub fn damped_step(h: &Matrix6<f64>, g: &Vector6<f64>, lambda: f64) -> Option<(Vector6<f64>, SolveMethod)> {
    let diag = h.diagonal();
    let dmax = diag.max().max(0.0);
    let floor = 1e-9 * dmax + 1e-12;
    let mut a = *h;
    for i in 0..6 {
        a[(i, i)] += lambda * diag[i].max(floor);
    }
    if let Some(ch) = a.cholesky() {
        let d = ch.solve(&(-g));
        if d.iter().all(|v| v.is_finite()) {
            return Some((d, SolveMethod::Cholesky));
        }
    }
    let mut shift = (1e-6 * dmax).max(1e-9);
    for _ in 0..6 {
        let mut b = a;
        for i in 0..6 {
            b[(i, i)] += shift;
        }
        if let Some(ch) = b.cholesky() {
            let d = ch.solve(&(-g));
            if d.iter().all(|v| v.is_finite()) {
                return Some((d, SolveMethod::ShiftedCholesky));
            }
        }
        shift *= 10.0;
    }
    let d = a.svd(true, true).solve(&(-g), 1e-12 * dmax.max(1e-12)).ok()?;
    d.iter().all(|v| v.is_finite()).then_some((d, SolveMethod::Svd))
}

/// The LM step `(δξ, δν)` of the 7×7 system `[[H, h_xd], [h_xdᵀ, h_dd]]`, gradient `(g, g_d)`, damping `lambda`
/// on the whole diagonal (floored as in [`damped_step`]). Without information on the nuisance (`h_dd` not
/// positive) it is held: `δν = 0` and the pose step is [`damped_step`]'s.
pub fn damped_step_with_nuisance(
    h: &Matrix6<f64>,
    g: &Vector6<f64>,
    h_xd: &Vector6<f64>,
    h_dd: f64,
    g_d: f64,
    lambda: f64,
) -> Option<(Vector6<f64>, f64, SolveMethod)> {
    let diag = h.diagonal();
    let dmax = diag.max().max(h_dd).max(0.0);
    let floor = 1e-9 * dmax + 1e-12;
    if h_dd.is_nan() || h_dd <= floor {
        return damped_step(h, g, lambda).map(|(d, how)| (d, 0.0, how));
    }
    let c = h_dd + lambda * h_dd;
    let mut a = *h;
    for i in 0..6 {
        a[(i, i)] += lambda * diag[i].max(floor);
    }
    let schur = a - h_xd * h_xd.transpose() / c;
    let gs = g - h_xd * (g_d / c);
    let (d, how) = damped_step(&schur, &gs, 0.0)?;
    let dn = -(g_d + h_xd.dot(&d)) / c;
    dn.is_finite().then_some((d, dn, how))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nuisance_step_solves_the_seven_by_seven_system() {
        let m = nalgebra::SMatrix::<f64, 7, 7>::from_fn(|i, j| ((i * 5 + j * 3) % 7) as f64 * 0.2 - 0.5);
        let full = m * m.transpose() + nalgebra::SMatrix::<f64, 7, 7>::identity() * 0.5;
        let gfull = nalgebra::SVector::<f64, 7>::from_fn(|i, _| i as f64 - 3.0);
        let h: Matrix6<f64> = full.fixed_view::<6, 6>(0, 0).into();
        let h_xd: Vector6<f64> = full.fixed_view::<6, 1>(0, 6).into();
        let g: Vector6<f64> = gfull.fixed_rows::<6>(0).into();
        for lambda in [0.0, 0.1] {
            let (d, dn, _) = damped_step_with_nuisance(&h, &g, &h_xd, full[(6, 6)], gfull[6], lambda).unwrap();
            let mut damped = full;
            for i in 0..7 {
                damped[(i, i)] *= 1.0 + lambda;
            }
            let x = nalgebra::SVector::<f64, 7>::from_fn(|i, _| if i < 6 { d[i] } else { dn });
            assert!((damped * x + gfull).norm() < 1e-9, "λ = {lambda}");
        }
        // No information on the nuisance: it is held and the pose step is the 6×6 one.
        let (d, dn, _) = damped_step_with_nuisance(&h, &g, &Vector6::zeros(), 0.0, 0.0, 0.1).unwrap();
        assert_eq!(dn, 0.0);
        assert!((d - damped_step(&h, &g, 0.1).unwrap().0).norm() < 1e-12);
    }

    #[test]
    fn positive_definite_uses_cholesky_and_solves() {
        let m = Matrix6::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 * 0.1);
        let h = m * m.transpose() + Matrix6::identity();
        let g = Vector6::from_fn(|i, _| i as f64 - 2.5);
        let (d, how) = damped_step(&h, &g, 0.0).unwrap();
        assert_eq!(how, SolveMethod::Cholesky);
        assert!((h * d + g).norm() < 1e-10);
    }

    #[test]
    fn indefinite_or_singular_falls_back() {
        let mut h = Matrix6::identity();
        h[(2, 2)] = -1.0;
        let g = Vector6::repeat(1.0);
        let (d, how) = damped_step(&h, &g, 1e-3).unwrap();
        assert_ne!(how, SolveMethod::Cholesky);
        assert!(d.iter().all(|v| v.is_finite()));
        // Rank-deficient (no rotation information, so no rotation gradient either): finite, damped step.
        let g = Vector6::new(1.0, 1.0, 1.0, 0.0, 0.0, 0.0);
        let mut h = Matrix6::zeros();
        for i in 0..3 {
            h[(i, i)] = 2.0;
        }
        let (d, _) = damped_step(&h, &g, 1e-3).unwrap();
        assert!(d.iter().all(|v| v.is_finite()));
        assert!((d[0] + 1.0 / (2.0 * 1.001)).abs() < 1e-9);
        assert!(d.fixed_rows::<3>(3).norm() < 1e-12);
    }
}
