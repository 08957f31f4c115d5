//! Running per-feature mean / variance (Chan et al. parallel merge, f64
//! accumulators) and clipped observation normalization.

use serde::{Deserialize, Serialize};

/// Running per-feature mean and (population) variance with f64 accumulators.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    /// Per-feature running mean.
    pub mean: Vec<f64>,
    /// Per-feature sum of squared deviations from the mean (M2).
    pub m2: Vec<f64>,
    /// Number of samples seen.
    pub count: f64,
    /// Normalized values are clipped to ±`clip`.
    pub clip: f32,
    /// Added to the variance before the square root.
    pub eps: f64,
}

impl RunningMeanStd {
    /// Empty statistics for `dim` features, clipping normalized values to ±`clip` (e.g. 5).
    pub fn new(dim: usize, clip: f32) -> Self {
        RunningMeanStd {
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
            count: 0.0,
            clip,
            eps: 1e-8,
        }
    }

    /// Number of features.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Population variance per feature (1 where no samples have been seen).
    pub fn variance(&self) -> Vec<f64> {
        if self.count <= 0.0 {
            return vec![1.0; self.dim()];
        }
        self.m2.iter().map(|&m| m / self.count).collect()
    }

    /// The frozen normalization as f32: per-feature mean and 1/√(var + eps), what
    /// [`crate::Policy`] applies (and what the ONNX export folds in).
    pub fn frozen_f32(&self) -> (Vec<f32>, Vec<f32>) {
        let mean = self.mean.iter().map(|&m| m as f32).collect();
        let inv_std = self
            .variance()
            .iter()
            .map(|&v| (1.0 / (v + self.eps).sqrt()) as f32)
            .collect();
        (mean, inv_std)
    }

    /// Merge another set of statistics into this one (Chan parallel formula).
    pub fn merge(&mut self, other: &RunningMeanStd) {
        assert_eq!(other.dim(), self.dim(), "dimension mismatch");
        if other.count <= 0.0 {
            return;
        }
        let (na, nb) = (self.count, other.count);
        let n = na + nb;
        for j in 0..self.dim() {
            let d = other.mean[j] - self.mean[j];
            self.mean[j] += d * nb / n;
            self.m2[j] += other.m2[j] + d * d * na * nb / n;
        }
        self.count = n;
    }

    /// Update with a row-major `[rows × dim]` batch (batch stats computed in two
    /// passes, then merged).
    pub fn update(&mut self, batch: &[f32]) {
        let d = self.dim();
        assert!(
            d > 0 && batch.len() % d == 0,
            "batch length must be a multiple of dim"
        );
        let rows = batch.len() / d;
        if rows == 0 {
            return;
        }
        let mut b = RunningMeanStd::new(d, self.clip);
        for row in batch.chunks_exact(d) {
            for (m, &x) in b.mean.iter_mut().zip(row) {
                *m += x as f64;
            }
        }
        for m in b.mean.iter_mut() {
            *m /= rows as f64;
        }
        for row in batch.chunks_exact(d) {
            for ((m2, &m), &x) in b.m2.iter_mut().zip(&b.mean).zip(row) {
                let e = x as f64 - m;
                *m2 += e * e;
            }
        }
        b.count = rows as f64;
        self.merge(&b);
    }

    /// Normalize a row-major `[rows × dim]` buffer in place: `clip((x − μ)/√(σ² + ε))`.
    pub fn normalize(&self, data: &mut [f32]) {
        let d = self.dim();
        assert!(
            d > 0 && data.len() % d == 0,
            "data length must be a multiple of dim"
        );
        let var = self.variance();
        let mean: Vec<f32> = self.mean.iter().map(|&m| m as f32).collect();
        let inv: Vec<f32> = var
            .iter()
            .map(|&v| (1.0 / (v + self.eps).sqrt()) as f32)
            .collect();
        let c = self.clip;
        for row in data.chunks_exact_mut(d) {
            for ((x, &m), &s) in row.iter_mut().zip(&mean).zip(&inv) {
                *x = ((*x - m) * s).clamp(-c, c);
            }
        }
    }

    /// Serialize to a JSON string.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("RunningMeanStd serializes")
    }

    /// Parse from a JSON string, checking internal consistency.
    pub fn from_json(s: &str) -> Result<Self, String> {
        let r: RunningMeanStd =
            serde_json::from_str(s).map_err(|e| format!("normalizer JSON: {e}"))?;
        if r.mean.len() != r.m2.len() {
            return Err(format!(
                "normalizer: mean has {} entries, m2 has {}",
                r.mean.len(),
                r.m2.len()
            ));
        }
        if r.count.is_nan() || r.count < 0.0 {
            return Err(format!("normalizer: invalid count {}", r.count));
        }
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(rows: usize, dim: usize) -> Vec<f32> {
        (0..rows * dim)
            .map(|k| ((k * 37 % 101) as f32) * 0.07 - 3.0 + (k % dim) as f32 * 10.0)
            .collect()
    }

    #[test]
    fn batched_merges_equal_one_pass() {
        let (rows, dim) = (97, 4);
        let x = data(rows, dim);
        let mut one = RunningMeanStd::new(dim, 5.0);
        one.update(&x);
        let mut inc = RunningMeanStd::new(dim, 5.0);
        for chunk in [0..10, 10..11, 11..50, 50..97] {
            inc.update(&x[chunk.start * dim..chunk.end * dim]);
        }
        // direct two-pass reference
        for j in 0..dim {
            let col: Vec<f64> = (0..rows).map(|r| x[r * dim + j] as f64).collect();
            let m = col.iter().sum::<f64>() / rows as f64;
            let v = col.iter().map(|c| (c - m).powi(2)).sum::<f64>() / rows as f64;
            assert!((one.mean[j] - m).abs() < 1e-12 && (inc.mean[j] - m).abs() < 1e-12);
            assert!((one.variance()[j] - v).abs() < 1e-10 && (inc.variance()[j] - v).abs() < 1e-10);
        }
        assert_eq!(inc.count, rows as f64);
    }

    #[test]
    fn normalize_centers_scales_and_clips() {
        let mut r = RunningMeanStd::new(2, 5.0);
        r.update(&[1.0, 10.0, 3.0, 10.0]);
        // feature 0: μ = 2, σ = 1; feature 1: μ = 10, σ = 0 → huge scale, clipped
        let mut x = [4.0f32, 10.0, 2.0, 11.0, 100.0, 9.0];
        r.normalize(&mut x);
        assert!((x[0] - 2.0).abs() < 1e-6);
        assert_eq!(x[1], 0.0);
        assert_eq!(x[2], 0.0);
        assert_eq!(x[3], 5.0);
        assert_eq!(x[4], 5.0);
        assert_eq!(x[5], -5.0);
        // no samples: identity (then clipped)
        let e = RunningMeanStd::new(2, 5.0);
        let mut y = [0.5f32, -7.0];
        e.normalize(&mut y);
        assert!((y[0] - 0.5).abs() < 1e-6 && y[1] == -5.0);
    }

    #[test]
    fn json_round_trip_and_errors() {
        let mut r = RunningMeanStd::new(3, 5.0);
        r.update(&data(11, 3));
        let back = RunningMeanStd::from_json(&r.to_json()).unwrap();
        assert_eq!(back, r);
        assert!(RunningMeanStd::from_json("{").is_err());
        let bad = r#"{"mean":[0.0],"m2":[],"count":1.0,"clip":5.0,"eps":1e-8}"#;
        assert!(RunningMeanStd::from_json(bad).unwrap_err().contains("m2"));
    }
}
