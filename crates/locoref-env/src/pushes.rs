//! The training pushes (paper Sec. III-B) and their extension for a robot: every
//! `env.disturbance.interval` seconds an opportunity, skipped with `skip_probability`, else a
//! magnitude from the upper half of [0, ceiling] with `upper_half_probability` (the lower half
//! otherwise) along one of the six body axes. Beyond the paper (each off by default): intervals
//! drawn from a range (repeated pushes down to ≈ 0.5 s apart), directions uniform on the
//! sphere, a mix of velocity jumps, force pulses of random duration and rotational kicks.

use crate::config::{DisturbanceConfig, DisturbanceMode, PushDirections};
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// One drawn push: its kind, its vector (Δv_b in m/s, or Δω_b in rad/s for a kick) and, for a
/// force pulse, its duration in ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Push {
    /// How it is applied.
    pub mode: DisturbanceMode,
    /// Body-frame velocity change (m/s), or angular-velocity change (rad/s) for a kick.
    pub vector_b: Vector3<f64>,
    /// Force-pulse duration (ticks of `dt`); 0 for instantaneous kinds.
    pub pulse_ticks: u32,
}

/// Seconds to the next push opportunity: `interval`, or uniform in `interval_range` when set.
pub fn next_interval(d: &DisturbanceConfig, rng: &mut ChaCha8Rng) -> f64 {
    match d.interval_range {
        [lo, hi] if lo < hi => rng.random_range(lo..=hi),
        [lo, hi] if lo > 0.0 && lo == hi => lo,
        _ => d.interval,
    }
}

/// One opportunity's draw under the curriculum's `ceiling` (m/s): `None` when skipped. With
/// the paper's settings it consumes exactly the paper schedule's draws (skip, half, magnitude,
/// axis), so runs without the extensions are unchanged.
pub fn sample_push(
    d: &DisturbanceConfig,
    ceiling: f64,
    dt: f64,
    rng: &mut ChaCha8Rng,
) -> Option<Push> {
    if rng.random_bool(d.skip_probability) {
        return None;
    }
    let upper = rng.random_bool(d.upper_half_probability);
    let u: f64 = rng.random_range(0.0..=1.0);
    let mag = if upper {
        ceiling * (0.5 + 0.5 * u)
    } else {
        ceiling * 0.5 * u
    };
    let dir = match d.directions {
        PushDirections::Axes => body_axis(&d.axis_weights, rng),
        // the mixing draw only when mixing, so a pure sphere draws as it always has
        PushDirections::Sphere
            if d.axes_probability > 0.0 && rng.random_bool(d.axes_probability) =>
        {
            body_axis(&d.axis_weights, rng)
        }
        PushDirections::Sphere => unit_sphere(rng),
    };
    let mode = match d.modes.len() {
        0 => d.mode,
        1 => d.modes[0],
        n => d.modes[rng.random_range(0..n)],
    };
    let (vector_b, pulse_ticks) = match mode {
        DisturbanceMode::VelocityJump => (dir * mag, 0),
        DisturbanceMode::AngularJump => (dir * (mag * d.angular_scale), 0),
        DisturbanceMode::ForcePulse => {
            let duration = match d.pulse_duration_range {
                [lo, hi] if lo < hi => rng.random_range(lo..=hi),
                _ => d.pulse_duration,
            };
            (dir * mag, ((duration / dt).round() as u32).max(1))
        }
    };
    Some(Push {
        mode,
        vector_b,
        pulse_ticks,
    })
}

/// One of the six signed body axes (+x, −x, +y, −y, +z, −z): each with probability 1/6 (the
/// paper's directions, one integer draw) or, with `weights`, in proportion to them (one
/// uniform draw).
fn body_axis(weights: &[f64], rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let axis = if weights.is_empty() {
        rng.random_range(0..6usize)
    } else {
        weighted_index(weights, rng.random_range(0.0..1.0))
    };
    let mut e = Vector3::zeros();
    e[axis / 2] = if axis % 2 == 0 { 1.0 } else { -1.0 };
    e
}

/// The index whose share of `weights`' cumulative sum holds `u` in [0, 1) (the last positive
/// weight for a `u` rounding past the sum).
fn weighted_index(weights: &[f64], u: f64) -> usize {
    let target = u * weights.iter().sum::<f64>();
    let mut acc = 0.0;
    let mut last = 0;
    for (i, &w) in weights.iter().enumerate() {
        if w > 0.0 {
            acc += w;
            last = i;
            if target < acc {
                return i;
            }
        }
    }
    last
}

/// A direction uniform on the unit sphere (rejection from the cube).
fn unit_sphere(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
            rng.random_range(-1.0..=1.0),
        );
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return v / n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The paper's schedule, written out as it was before the extensions: the draws a default
    /// configuration must still make, in the same order.
    fn paper_push(
        d: &DisturbanceConfig,
        ceiling: f64,
        rng: &mut ChaCha8Rng,
    ) -> Option<Vector3<f64>> {
        if rng.random_bool(d.skip_probability) {
            return None;
        }
        let upper = rng.random_bool(d.upper_half_probability);
        let u: f64 = rng.random_range(0.0..=1.0);
        let mag = if upper {
            ceiling * (0.5 + 0.5 * u)
        } else {
            ceiling * 0.5 * u
        };
        let dir = rng.random_range(0..6usize);
        let mut e = Vector3::zeros();
        e[dir / 2] = if dir % 2 == 0 { 1.0 } else { -1.0 };
        Some(e * mag)
    }

    #[test]
    fn the_default_schedule_is_the_papers_draw_for_draw() {
        let d = DisturbanceConfig::default();
        let mut a = ChaCha8Rng::seed_from_u64(9);
        let mut b = a.clone();
        for _ in 0..500 {
            let p = sample_push(&d, 3.0, 0.002, &mut a);
            let want = paper_push(&d, 3.0, &mut b);
            assert_eq!(p.map(|p| p.vector_b), want);
            assert!(p.is_none_or(|p| p.mode == DisturbanceMode::VelocityJump));
            assert_eq!(next_interval(&d, &mut a), 1.6);
        }
        assert_eq!(a, b, "the same number of draws");
    }

    #[test]
    fn the_extensions_draw_what_they_say() {
        let d = DisturbanceConfig {
            directions: PushDirections::Sphere,
            interval_range: [0.5, 1.6],
            modes: vec![
                DisturbanceMode::VelocityJump,
                DisturbanceMode::ForcePulse,
                DisturbanceMode::AngularJump,
            ],
            pulse_duration_range: [0.05, 0.3],
            angular_scale: 2.0,
            skip_probability: 0.0,
            ..DisturbanceConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut seen = [0usize; 3];
        let mut mean_dir = Vector3::zeros();
        let n = 3000;
        for _ in 0..n {
            let i = next_interval(&d, &mut rng);
            assert!((0.5..=1.6).contains(&i));
            let p = sample_push(&d, 2.0, 0.002, &mut rng).unwrap();
            let m = p.vector_b.norm();
            match p.mode {
                DisturbanceMode::VelocityJump => {
                    seen[0] += 1;
                    assert!(m <= 2.0 + 1e-12 && p.pulse_ticks == 0);
                    mean_dir += p.vector_b / m.max(1e-12);
                }
                DisturbanceMode::ForcePulse => {
                    seen[1] += 1;
                    assert!((25..=150).contains(&p.pulse_ticks), "{}", p.pulse_ticks);
                }
                DisturbanceMode::AngularJump => {
                    seen[2] += 1;
                    assert!(m <= 4.0 + 1e-12);
                }
            }
        }
        assert!(seen.iter().all(|&k| k > n / 4), "{seen:?}");
        // directions uniform on the sphere: the mean unit vector is near zero
        assert!((mean_dir / seen[0] as f64).norm() < 0.1, "{mean_dir}");
    }

    #[test]
    fn axes_probability_mixes_the_papers_axes_into_the_sphere() {
        let on_axis = |v: Vector3<f64>| v.iter().filter(|x| x.abs() > 1e-12).count() == 1;
        let sphere = DisturbanceConfig {
            directions: PushDirections::Sphere,
            skip_probability: 0.0,
            ..DisturbanceConfig::default()
        };
        let mixed = DisturbanceConfig {
            axes_probability: 0.5,
            ..sphere.clone()
        };
        let (n, mut axis, mut up) = (4000, 0usize, 0usize);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..n {
            let v = sample_push(&mixed, 2.0, 0.002, &mut rng).unwrap().vector_b;
            if on_axis(v) {
                axis += 1;
                up += usize::from(v.z > 0.0);
            }
        }
        // half on an axis (binomial SD 32 of 4000), a sixth of those straight up
        assert!((axis as f64 - 2000.0).abs() < 150.0, "{axis}");
        assert!(
            (up as f64 - axis as f64 / 6.0).abs() < 60.0,
            "{up} of {axis}"
        );
        // off (0) a sphere draws exactly as before: no mixing draw is taken
        let (mut a, mut b) = (ChaCha8Rng::seed_from_u64(5), ChaCha8Rng::seed_from_u64(5));
        for _ in 0..200 {
            let p = sample_push(&sphere, 2.0, 0.002, &mut a).unwrap().vector_b;
            let _ = b.random_bool(sphere.skip_probability);
            let upper = b.random_bool(sphere.upper_half_probability);
            let u: f64 = b.random_range(0.0..=1.0);
            let mag = 2.0 * if upper { 0.5 + 0.5 * u } else { 0.5 * u };
            assert_eq!(p, unit_sphere(&mut b) * mag);
            assert!(!on_axis(p));
        }
        // and a mix asked of the axes is refused, naming the key
        let mut cfg = crate::config::EnvConfig::default();
        cfg.disturbance.axes_probability = 0.5;
        let e = cfg.validate().unwrap_err();
        assert!(e.contains("axes_probability"), "{e}");
        cfg.disturbance.directions = PushDirections::Sphere;
        cfg.disturbance.axes_probability = 1.5;
        assert!(cfg.validate().unwrap_err().contains("[0, 1]"));
    }

    #[test]
    fn axis_weights_draw_the_axes_in_proportion() {
        let d = DisturbanceConfig {
            axis_weights: vec![1.0, 1.0, 1.0, 1.0, 0.0, 3.0],
            skip_probability: 0.0,
            ..DisturbanceConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let (n, mut count) = (8000usize, [0usize; 6]);
        for _ in 0..n {
            let v = sample_push(&d, 3.0, 0.002, &mut rng).unwrap().vector_b;
            let k = (0..3).find(|&k| v[k] != 0.0).unwrap();
            count[2 * k + usize::from(v[k] < 0.0)] += 1;
        }
        // weights 1 : 1 : 1 : 1 : 0 : 3 of 7 (binomial SD of the down share's count: 44)
        assert_eq!(count[4], 0, "a zero weight is never drawn: {count:?}");
        assert!(
            (count[5] as f64 - n as f64 * 3.0 / 7.0).abs() < 200.0,
            "{count:?}"
        );
        for c in &count[..4] {
            assert!((*c as f64 - n as f64 / 7.0).abs() < 160.0, "{count:?}");
        }
        assert_eq!(weighted_index(&[0.0, 2.0, 0.0], 0.999_999_999_9), 1);
        assert_eq!(weighted_index(&[1.0, 1.0], 0.0), 0);
        // bad weights are refused, naming the key
        for bad in [
            vec![1.0; 5],
            vec![1.0, 1.0, 1.0, 1.0, 1.0, -1.0],
            vec![0.0; 6],
        ] {
            let mut cfg = crate::config::EnvConfig::default();
            cfg.disturbance.axis_weights = bad;
            let e = cfg.validate().unwrap_err();
            assert!(e.contains("axis_weights"), "{e}");
        }
    }
}
