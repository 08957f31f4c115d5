//! Small fixed-size linear-algebra kernels for the WBIC hot path (no allocation).

use nalgebra::{Cholesky, Matrix3, SMatrix, SymmetricEigen};

/// Pseudo-inverse `Jᵀ (J W Jᵀ)⁺` of a 3-row task Jacobian, weighted by the symmetric positive
/// matrix `w` (`None`: identity); with `w = M⁻¹` it is the dynamically consistent inverse J̄.
/// Eigenvalues of `J W Jᵀ` below `eig_threshold` are treated as zero (a thresholded SVD).
pub fn weighted_pinv<const C: usize>(
    j: &SMatrix<f64, 3, C>,
    w: Option<&SMatrix<f64, C, C>>,
    eig_threshold: f64,
) -> SMatrix<f64, C, 3> {
    let wjt: SMatrix<f64, C, 3> = match w {
        Some(w) => w * j.transpose(),
        None => j.transpose(),
    };
    let a: Matrix3<f64> = j * wjt;
    wjt * sym_pinv3(&a, eig_threshold)
}

/// Thresholded pseudo-inverse of a symmetric positive semi-definite 3×3 matrix.
pub fn sym_pinv3(a: &Matrix3<f64>, eig_threshold: f64) -> Matrix3<f64> {
    // Fast path: a well-conditioned matrix factors by Cholesky.
    let max_diag = a[(0, 0)].max(a[(1, 1)]).max(a[(2, 2)]);
    if let Some(ch) = Cholesky::new(*a) {
        let l = ch.l_dirty();
        let min_piv = (0..3)
            .map(|i| l[(i, i)] * l[(i, i)])
            .fold(f64::INFINITY, f64::min);
        if min_piv > eig_threshold.max(1e-12 * max_diag) * 100.0 {
            return ch.inverse();
        }
    }
    let eig = SymmetricEigen::new(*a);
    let mut out = Matrix3::zeros();
    for k in 0..3 {
        let lam = eig.eigenvalues[k];
        if lam > eig_threshold {
            let v = eig.eigenvectors.column(k);
            out += (v * v.transpose()) / lam;
        }
    }
    out
}

/// Pseudo-inverse `Jᵀ (J W Jᵀ)⁻¹` for a stacked contact Jacobian whose inactive rows are zero:
/// those rows' diagonal is padded with 1 so the Cholesky factor exists, which leaves the active
/// block's inverse exact and the inactive columns of the result zero.
pub fn masked_pinv<const R: usize, const C: usize>(
    j: &SMatrix<f64, R, C>,
    w: Option<&SMatrix<f64, C, C>>,
    active_rows: &[bool; R],
    eig_threshold: f64,
) -> SMatrix<f64, C, R> {
    let wjt: SMatrix<f64, C, R> = match w {
        Some(w) => w * j.transpose(),
        None => j.transpose(),
    };
    let mut a: SMatrix<f64, R, R> = j * wjt;
    for (i, &act) in active_rows.iter().enumerate() {
        if !act {
            for k in 0..R {
                a[(i, k)] = 0.0;
                a[(k, i)] = 0.0;
            }
            a[(i, i)] = 1.0;
        }
    }
    let inv = match Cholesky::new(a) {
        Some(ch) => ch.inverse(),
        None => {
            // Rank-deficient contact set (e.g. a singular leg): damped inverse.
            let damped = a + SMatrix::<f64, R, R>::identity() * eig_threshold.max(1e-9);
            match Cholesky::new(damped) {
                Some(ch) => ch.inverse(),
                None => SMatrix::<f64, R, R>::zeros(),
            }
        }
    };
    let mut out = wjt * inv;
    for (i, &act) in active_rows.iter().enumerate() {
        if !act {
            out.column_mut(i).fill(0.0);
        }
    }
    out
}

/// Inverse of a floating-base quadruped's 18×18 mass matrix by its structure: the four 3×3 leg
/// blocks couple only through the 6 base coordinates, so
/// M⁻¹ = [[S⁻¹, −S⁻¹BD⁻¹], [−D⁻¹BᵀS⁻¹, D⁻¹ + D⁻¹BᵀS⁻¹BD⁻¹]] with D block-diagonal and
/// S = A − B D⁻¹ Bᵀ. `None` if M is not positive definite.
pub fn floating_base_inverse(m: &SMatrix<f64, 18, 18>) -> Option<SMatrix<f64, 18, 18>> {
    let a = m.fixed_view::<6, 6>(0, 0).into_owned();
    let b = m.fixed_view::<6, 12>(0, 6).into_owned();
    // D⁻¹ Bᵀ, leg by leg.
    let mut dinv = [Matrix3::zeros(); 4];
    let mut dinv_bt = SMatrix::<f64, 12, 6>::zeros();
    for leg in 0..4 {
        let d = m.fixed_view::<3, 3>(6 + 3 * leg, 6 + 3 * leg).into_owned();
        dinv[leg] = Cholesky::new(d)?.inverse();
        let bt = b.fixed_columns::<3>(3 * leg).transpose();
        dinv_bt
            .fixed_rows_mut::<3>(3 * leg)
            .copy_from(&(dinv[leg] * bt));
    }
    let s = a - b * dinv_bt;
    let s_inv = Cholesky::new(s)?.inverse();
    let lower_left = -(dinv_bt * s_inv); // −D⁻¹BᵀS⁻¹ (12×6)
    let mut out = SMatrix::<f64, 18, 18>::zeros();
    out.fixed_view_mut::<6, 6>(0, 0).copy_from(&s_inv);
    out.fixed_view_mut::<12, 6>(6, 0).copy_from(&lower_left);
    out.fixed_view_mut::<6, 12>(0, 6)
        .copy_from(&lower_left.transpose());
    let mut dd = -(lower_left * dinv_bt.transpose()); // D⁻¹BᵀS⁻¹BD⁻¹
    for leg in 0..4 {
        let mut blk = dd.fixed_view_mut::<3, 3>(3 * leg, 3 * leg);
        blk += dinv[leg];
    }
    out.fixed_view_mut::<12, 12>(6, 6).copy_from(&dd);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floating_base_inverse_matches_dense_inverse() {
        // An SPD matrix with the quadruped's sparsity: legs couple only via the base.
        let mut m = SMatrix::<f64, 18, 18>::zeros();
        for i in 0..18 {
            for j in 0..18 {
                let same_leg = i >= 6 && j >= 6 && (i - 6) / 3 == (j - 6) / 3;
                let base = i < 6 && j < 6;
                let coupling = (i < 6) != (j < 6);
                let x = (((i * 13 + j * 7 + i * j) % 11) as f64 - 5.0) * 0.02;
                if i == j {
                    m[(i, j)] = if i < 6 { 10.0 } else { 2.0 };
                } else if base || same_leg || coupling {
                    m[(i, j)] = x;
                }
            }
        }
        m = (m + m.transpose()) * 0.5;
        assert!(m.cholesky().is_some());
        let want = m.try_inverse().unwrap();
        let got = floating_base_inverse(&m).unwrap();
        assert!(
            (got - want).norm() < 1e-9 * want.norm(),
            "{}",
            (got - want).norm()
        );
        assert!((got * m - SMatrix::<f64, 18, 18>::identity()).norm() < 1e-9);
        let mut bad = m;
        bad[(7, 7)] = -1.0;
        assert!(floating_base_inverse(&bad).is_none());
    }

    #[test]
    fn pinv_of_full_row_rank_is_right_inverse() {
        let j = SMatrix::<f64, 3, 6>::from_fn(|r, c| ((r * 7 + c * 3) % 5) as f64 - 1.7 + r as f64);
        let p = weighted_pinv(&j, None, 1e-9);
        assert!((j * p - Matrix3::identity()).norm() < 1e-10);
    }

    #[test]
    fn weighted_pinv_is_dynamically_consistent() {
        let j = SMatrix::<f64, 3, 5>::from_fn(|r, c| ((r * 3 + c * 5) % 7) as f64 - 2.5);
        let a = SMatrix::<f64, 5, 5>::from_fn(|r, c| ((r + 2 * c) % 4) as f64 * 0.3);
        let m = a * a.transpose() + SMatrix::<f64, 5, 5>::identity();
        let minv = m.try_inverse().unwrap();
        let jbar = weighted_pinv(&j, Some(&minv), 1e-12);
        assert!((j * jbar - Matrix3::identity()).norm() < 1e-9);
        // J̄ = M⁻¹ Jᵀ Λ: M J̄ lies in the row space of J.
        let mj = m * jbar;
        let lam = (j * minv * j.transpose()).try_inverse().unwrap();
        assert!((mj - j.transpose() * lam).norm() < 1e-9);
    }

    #[test]
    fn pinv_drops_singular_directions() {
        let u = nalgebra::Vector3::new(1.0, 2.0, -1.0);
        let v = nalgebra::SVector::<f64, 4>::new(0.5, -1.0, 2.0, 1.0);
        let j: SMatrix<f64, 3, 4> = u * v.transpose();
        let p = weighted_pinv(&j, None, 1e-9);
        // Moore–Penrose conditions J P J = J and P J P = P.
        assert!((j * p * j - j).norm() < 1e-9);
        assert!((p * j * p - p).norm() < 1e-9);
    }

    #[test]
    fn masked_pinv_matches_pinv_of_active_rows() {
        let full = SMatrix::<f64, 6, 8>::from_fn(|r, c| {
            (((r + 1) * (c + 2)) % 7) as f64 + 0.1 * r as f64 - 2.0
        });
        let mut masked = full;
        for r in 3..6 {
            masked.row_mut(r).fill(0.0);
        }
        let act = [true, true, true, false, false, false];
        let p = masked_pinv(&masked, None, &act, 1e-9);
        let top = full.fixed_rows::<3>(0).into_owned();
        let p_top = weighted_pinv(&top, None, 1e-9);
        assert!((p.fixed_columns::<3>(0) - p_top).norm() < 1e-9);
        assert_eq!(p.fixed_columns::<3>(3).norm(), 0.0);
    }
}
