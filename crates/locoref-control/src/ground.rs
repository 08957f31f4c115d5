//! The local ground under the robot, from its stance feet: each foot's last contact point
//! (its centre while in stance, lowered by the stance foot height) and the plane
//! z = a + b·x + c·y fitted to the four points by least squares. The backbone can take its
//! touchdown heights and its body height reference from it instead of assuming a flat floor
//! at z = 0 (`[controller.ground]`, off by default: the paper's flat-ground backbone).

use crate::types::NLEGS;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// `[controller.ground]`: which references follow the local ground (both off: the paper).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroundConfig {
    /// Touchdown heights (and so the swing apex, the higher end plus the clearance) on the
    /// local ground plane at each foothold instead of `planner.touchdown_height_w` above z = 0.
    pub footholds: bool,
    /// The body height reference `body.nominal_height` above the local ground plane at the
    /// body's desired position instead of above z = 0.
    pub body_height: bool,
    /// Height of a stance foot's centre above the ground (m): the foot sphere sinks into the
    /// Go2 model's compliant contact (as `env.estimator.stance_foot_height`).
    pub stance_foot_height: f64,
    /// Largest gradient |∇z| of the fitted plane (the plane is flattened to it; ≈ 35°).
    pub max_gradient: f64,
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self {
            footholds: false,
            body_height: false,
            stance_foot_height: 0.008,
            max_gradient: 0.7,
        }
    }
}

impl GroundConfig {
    /// Whether this is the default (nothing follows the ground; not serialized).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Whether any reference follows the ground.
    pub fn enabled(&self) -> bool {
        self.footholds || self.body_height
    }

    /// Checks the values; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        if !self.stance_foot_height.is_finite() {
            return Err(format!(
                "controller.ground.stance_foot_height must be finite, got {}",
                self.stance_foot_height
            ));
        }
        if !(self.max_gradient.is_finite() && self.max_gradient >= 0.0) {
            return Err(format!(
                "controller.ground.max_gradient must be finite and >= 0, got {}",
                self.max_gradient
            ));
        }
        Ok(())
    }
}

/// Below this determinant (m⁴ scale) of the centred normal equations the four points do not
/// span a plane (collinear): the ground is taken level at their mean height.
const DEGENERATE: f64 = 1e-10;

/// The local ground plane from the feet's last contact points (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalGround {
    /// Each foot's last contact point (world, m).
    points_w: [Vector3<f64>; NLEGS],
    /// The plane z = a + b·x + c·y as (a, b, c).
    plane: Vector3<f64>,
}

impl Default for LocalGround {
    fn default() -> Self {
        Self {
            points_w: [Vector3::zeros(); NLEGS],
            plane: Vector3::zeros(),
        }
    }
}

impl LocalGround {
    /// Starts with every foot standing: its contact point below its centre `feet_w`.
    pub fn reset(&mut self, cfg: &GroundConfig, feet_w: &[Vector3<f64>; NLEGS]) {
        self.update(cfg, &[true; NLEGS], feet_w);
    }

    /// One tick: every foot in `contact` moves its contact point below its centre `feet_w`;
    /// the others keep theirs; the plane is refitted.
    pub fn update(
        &mut self,
        cfg: &GroundConfig,
        contact: &[bool; NLEGS],
        feet_w: &[Vector3<f64>; NLEGS],
    ) {
        for leg in 0..NLEGS {
            if contact[leg] {
                self.points_w[leg] = feet_w[leg] - Vector3::new(0.0, 0.0, cfg.stance_foot_height);
            }
        }
        self.fit(cfg.max_gradient);
    }

    fn fit(&mut self, max_gradient: f64) {
        let n = NLEGS as f64;
        let mean = self.points_w.iter().sum::<Vector3<f64>>() / n;
        // centred least squares for the gradient: [Σxx Σxy; Σxy Σyy] (b, c) = (Σxz, Σyz)
        let (mut sxx, mut sxy, mut syy, mut sxz, mut syz) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for p in &self.points_w {
            let d = p - mean;
            sxx += d.x * d.x;
            sxy += d.x * d.y;
            syy += d.y * d.y;
            sxz += d.x * d.z;
            syz += d.y * d.z;
        }
        let det = sxx * syy - sxy * sxy;
        let (mut b, mut c) = if det > DEGENERATE {
            ((syy * sxz - sxy * syz) / det, (sxx * syz - sxy * sxz) / det)
        } else {
            (0.0, 0.0)
        };
        let g = (b * b + c * c).sqrt();
        if g > max_gradient {
            b *= max_gradient / g;
            c *= max_gradient / g;
        }
        self.plane = Vector3::new(mean.z - b * mean.x - c * mean.y, b, c);
    }

    /// The ground's height (world z, m) at (x, y).
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        self.plane.x + self.plane.y * x + self.plane.z * y
    }

    /// The plane's gradient (∂z/∂x, ∂z/∂y).
    pub fn gradient(&self) -> [f64; 2] {
        [self.plane.y, self.plane.z]
    }

    /// The plane's upward unit normal.
    pub fn normal(&self) -> Vector3<f64> {
        Vector3::new(-self.plane.y, -self.plane.z, 1.0).normalize()
    }

    /// Each foot's last contact point (world, m).
    pub fn points_w(&self) -> &[Vector3<f64>; NLEGS] {
        &self.points_w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    fn solve3(a: Matrix3<f64>, b: Vector3<f64>) -> Vector3<f64> {
        a.lu().solve(&b).expect("regular")
    }

    fn cfg() -> GroundConfig {
        GroundConfig {
            footholds: true,
            body_height: true,
            ..GroundConfig::default()
        }
    }

    /// Foot centres at the nominal stance on the plane z = z0 + bx·x + by·y.
    fn feet_on(z0: f64, bx: f64, by: f64, at: [f64; 2]) -> [Vector3<f64>; NLEGS] {
        let s = cfg().stance_foot_height;
        [[0.19, -0.14], [0.19, 0.14], [-0.19, -0.14], [-0.19, 0.14]].map(|[x, y]| {
            let (x, y) = (at[0] + x, at[1] + y);
            Vector3::new(x, y, z0 + bx * x + by * y + s)
        })
    }

    #[test]
    fn four_feet_on_a_slope_give_its_plane() {
        let mut g = LocalGround::default();
        let (bx, by) = (10f64.to_radians().tan(), -0.05);
        g.reset(&cfg(), &feet_on(0.3, bx, by, [2.0, -1.0]));
        for (x, y) in [(2.0, -1.0), (2.5, -0.8), (1.0, 0.3)] {
            let want = 0.3 + bx * x + by * y;
            assert!((g.height_at(x, y) - want).abs() < 1e-12, "({x}, {y})");
        }
        assert!((g.gradient()[0] - bx).abs() < 1e-12 && (g.gradient()[1] - by).abs() < 1e-12);
        let n = g.normal();
        assert!((n.dot(&Vector3::new(1.0, 0.0, bx))).abs() < 1e-12, "{n}");
        // the same as the normal equations of z = a + b x + c y solved directly
        let p = g.points_w();
        let mut a = Matrix3::zeros();
        let mut r = Vector3::zeros();
        for q in p {
            let row = Vector3::new(1.0, q.x, q.y);
            a += row * row.transpose();
            r += row * q.z;
        }
        let abc = solve3(a, r);
        assert!((abc - Vector3::new(g.height_at(0.0, 0.0), bx, by)).norm() < 1e-9);
    }

    #[test]
    fn swing_feet_keep_their_last_contact_and_steps_tilt_the_plane() {
        let c = cfg();
        let mut g = LocalGround::default();
        g.reset(&c, &feet_on(0.0, 0.0, 0.0, [0.0, 0.0]));
        assert!(g.height_at(0.0, 0.0).abs() < 1e-12);
        // the front feet swing (high in the air): the plane does not move
        let mut feet = feet_on(0.0, 0.0, 0.0, [0.0, 0.0]);
        feet[0].z += 0.08;
        feet[1].z += 0.08;
        g.update(&c, &[false, false, true, true], &feet);
        assert!(g.height_at(0.3, 0.0).abs() < 1e-12);
        // they land on a 10 cm step: the plane through two feet at 0 and two at 0.1 m
        feet[0].z = 0.1 + c.stance_foot_height;
        feet[1].z = 0.1 + c.stance_foot_height;
        g.update(&c, &[true, true, true, true], &feet);
        assert!((g.height_at(0.0, 0.0) - 0.05).abs() < 1e-12);
        assert!((g.height_at(0.19, 0.0) - 0.1).abs() < 1e-12);
        assert!((g.gradient()[0] - 0.1 / 0.38).abs() < 1e-12);
    }

    #[test]
    fn degenerate_and_steep_contacts_are_bounded() {
        let c = GroundConfig {
            max_gradient: 0.5,
            ..cfg()
        };
        let mut g = LocalGround::default();
        // all four points on one line: level at the mean height
        let line = [0.0, 0.1, 0.2, 0.3].map(|x| Vector3::new(x, 0.0, x + c.stance_foot_height));
        g.reset(&c, &line);
        assert_eq!(g.gradient(), [0.0, 0.0]);
        assert!((g.height_at(5.0, 5.0) - 0.15).abs() < 1e-12);
        // a 45° plane is flattened to the largest gradient, through the feet's mean
        g.reset(&c, &feet_on(0.0, 1.0, 0.0, [0.0, 0.0]));
        assert!((g.gradient()[0] - 0.5).abs() < 1e-12);
        assert!(g.height_at(0.0, 0.0).abs() < 1e-12);
    }
}
