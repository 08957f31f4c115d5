//! Small fixed-size linear-algebra kernels for the WBIC hot path (no allocation).

use nalgebra::{Cholesky, Matrix3, SMatrix, SymmetricEigen};

/// `a · b` for small fixed-size matrices, written as column-major axpy loops that the compiler
/// unrolls and vectorizes for these shapes (nalgebra's generic product is several times slower
/// at 18×18·18×3).
#[inline]
pub fn mul<const R: usize, const K: usize, const C: usize>(
    a: &SMatrix<f64, R, K>,
    b: &SMatrix<f64, K, C>,
) -> SMatrix<f64, R, C> {
    let mut out = SMatrix::<f64, R, C>::zeros();
    add_mul(&mut out, 1.0, a, b);
    out
}

/// `n ← n + s · a · b` in place (same kernel as [`mul`]).
#[inline]
pub fn add_mul<const R: usize, const K: usize, const C: usize>(
    n: &mut SMatrix<f64, R, C>,
    s: f64,
    a: &SMatrix<f64, R, K>,
    b: &SMatrix<f64, K, C>,
) {
    let a = a.as_slice();
    let b = b.as_slice();
    let n = n.as_mut_slice();
    for c in 0..C {
        let bc = &b[c * K..(c + 1) * K];
        // Accumulate the column in a local array (registers), one load/store of `n`.
        let mut v = [0.0; R];
        for k in 0..K {
            let bk = bc[k];
            let acol = &a[k * R..(k + 1) * R];
            for r in 0..R {
                v[r] += acol[r] * bk;
            }
        }
        let col = &mut n[c * R..(c + 1) * R];
        for r in 0..R {
            col[r] += s * v[r];
        }
    }
}

/// Pseudo-inverse `Jᵀ (J W Jᵀ)⁺` of a 3-row task Jacobian, weighted by the symmetric positive
/// matrix `w` (`None`: identity); with `w = M⁻¹` it is the dynamically consistent inverse J̄.
/// Eigenvalues of `J W Jᵀ` below `eig_threshold` are treated as zero (a thresholded SVD).
pub fn weighted_pinv<const C: usize>(
    j: &SMatrix<f64, 3, C>,
    w: Option<&SMatrix<f64, C, C>>,
    eig_threshold: f64,
) -> SMatrix<f64, C, 3> {
    let jt = j.transpose();
    let wjt: SMatrix<f64, C, 3> = match w {
        Some(w) => mul(w, &jt),
        None => jt,
    };
    let a: Matrix3<f64> = mul(j, &wjt);
    mul(&wjt, &sym_pinv3(&a, eig_threshold))
}

/// Thresholded pseudo-inverse of a symmetric positive semi-definite 3×3 matrix.
pub fn sym_pinv3(a: &Matrix3<f64>, eig_threshold: f64) -> Matrix3<f64> {
    // Fast path: a well-conditioned matrix is inverted in closed form (cofactors / det). For a
    // PSD matrix λ_min ≥ det / (λ_max λ_mid) ≥ det / tr², so the test below guarantees every
    // eigenvalue clears the threshold, where the eigen path would keep all three anyway.
    let max_diag = a[(0, 0)].max(a[(1, 1)]).max(a[(2, 2)]);
    let tr = a[(0, 0)] + a[(1, 1)] + a[(2, 2)];
    let sym = |i: usize, j: usize| 0.5 * (a[(i, j)] + a[(j, i)]);
    let (det, adj) = sym_adjugate3([
        a[(0, 0)],
        sym(0, 1),
        sym(0, 2),
        a[(1, 1)],
        sym(1, 2),
        a[(2, 2)],
    ]);
    if tr > 0.0 && det > eig_threshold.max(1e-12 * max_diag) * 100.0 * tr * tr {
        return adj * (1.0 / det);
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

/// Determinant and adjugate (cofactor matrix) of the symmetric 3×3 matrix with upper triangle
/// `[a00, a01, a02, a11, a12, a22]`.
fn sym_adjugate3([a00, a01, a02, a11, a12, a22]: [f64; 6]) -> (f64, Matrix3<f64>) {
    let c00 = a11 * a22 - a12 * a12;
    let c01 = a02 * a12 - a01 * a22;
    let c02 = a01 * a12 - a02 * a11;
    let c11 = a00 * a22 - a02 * a02;
    let c12 = a01 * a02 - a00 * a12;
    let c22 = a00 * a11 - a01 * a01;
    let det = a00 * c00 + a01 * c01 + a02 * c02;
    #[rustfmt::skip]
    let adj = Matrix3::new(
        c00, c01, c02,
        c01, c11, c12,
        c02, c12, c22,
    );
    (det, adj)
}

/// Inverse of a symmetric positive definite 3×3 matrix by cofactors; `None` unless all leading
/// minors are positive (Sylvester's criterion).
pub fn spd_inverse3(a: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let (det, adj) = sym_adjugate3([
        a[(0, 0)],
        a[(0, 1)],
        a[(0, 2)],
        a[(1, 1)],
        a[(1, 2)],
        a[(2, 2)],
    ]);
    if !(a[(0, 0)] > 0.0 && adj[(2, 2)] > 0.0 && det > 0.0) {
        return None;
    }
    Some(adj * (1.0 / det))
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
    let jt = j.transpose();
    let wjt: SMatrix<f64, C, R> = match w {
        Some(w) => mul(w, &jt),
        None => jt,
    };
    let mut a: SMatrix<f64, R, R> = mul(j, &wjt);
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
    let mut out = mul(&wjt, &inv);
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
        dinv[leg] = spd_inverse3(&d)?;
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
    fn small_products_match_nalgebra() {
        let a = SMatrix::<f64, 18, 3>::from_fn(|r, c| ((r * 5 + c * 7) % 11) as f64 - 4.5);
        let b = SMatrix::<f64, 3, 18>::from_fn(|r, c| ((r * 3 + c * 2) % 9) as f64 * 0.3 - 1.0);
        assert!((mul(&a, &b) - a * b).norm() < 1e-12);
        assert!((mul(&b, &a) - b * a).norm() < 1e-12);
        let mut n = SMatrix::<f64, 18, 18>::from_fn(|r, c| (r + 2 * c) as f64);
        let want = n - a * b * 0.5;
        add_mul(&mut n, -0.5, &a, &b);
        assert!((n - want).norm() < 1e-12);
    }

    #[test]
    fn closed_form_3x3_inverses_match_nalgebra() {
        let b = Matrix3::new(0.9, 0.2, -0.1, 0.3, 1.1, 0.4, -0.2, 0.1, 0.7);
        let a = b * b.transpose() + Matrix3::identity() * 0.05;
        let want = a.try_inverse().unwrap();
        assert!((spd_inverse3(&a).unwrap() - want).norm() < 1e-12 * want.norm());
        assert!((sym_pinv3(&a, 1e-9) - want).norm() < 1e-12 * want.norm());
        let mut indefinite = a;
        indefinite[(2, 2)] = -1.0;
        assert!(spd_inverse3(&indefinite).is_none());
        // Rank 2: the pseudo-inverse (eigen path), not an inverse.
        let u = nalgebra::Vector3::new(1.0, 0.0, 0.0);
        let v = nalgebra::Vector3::new(0.0, 2.0, 1.0);
        let r2 = u * u.transpose() + v * v.transpose();
        let p = sym_pinv3(&r2, 1e-9);
        assert!((r2 * p * r2 - r2).norm() < 1e-9);
        assert!((p * r2 * p - p).norm() < 1e-9);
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
