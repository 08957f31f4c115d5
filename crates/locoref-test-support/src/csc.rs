//! Dense matrices as clarabel's compressed sparse column matrices.

use clarabel::algebra::CscMatrix;

/// The `rows × cols` row-major `data` as a CSC matrix of its non-zero entries; with
/// `upper_only`, entries below the diagonal are dropped (clarabel's `P` is upper triangular).
pub fn dense_to_csc(rows: usize, cols: usize, data: &[f64], upper_only: bool) -> CscMatrix<f64> {
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..cols {
        for i in 0..rows {
            if upper_only && i > j {
                continue;
            }
            let v = data[i * cols + j];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

#[cfg(test)]
mod tests {
    use super::dense_to_csc;

    #[test]
    fn keeps_non_zeros_column_by_column_and_drops_the_lower_triangle_on_request() {
        // [[1, 2, 0],
        //  [3, 0, 4]]
        let a = dense_to_csc(2, 3, &[1.0, 2.0, 0.0, 3.0, 0.0, 4.0], false);
        assert_eq!((a.m, a.n), (2, 3));
        assert_eq!(a.colptr, vec![0, 2, 3, 4]);
        assert_eq!(a.rowval, vec![0, 1, 0, 1]);
        assert_eq!(a.nzval, vec![1.0, 3.0, 2.0, 4.0]);

        // [[5, 6],
        //  [6, 7]] upper triangle only
        let p = dense_to_csc(2, 2, &[5.0, 6.0, 6.0, 7.0], true);
        assert_eq!(p.colptr, vec![0, 1, 3]);
        assert_eq!(p.rowval, vec![0, 0, 1]);
        assert_eq!(p.nzval, vec![5.0, 6.0, 7.0]);
    }
}
