//! Per-episode randomization of the robot and its sensors (`[env.domain]`), for a policy that
//! meets a real Go2: an unknown payload on the trunk (and the centre-of-mass shift it brings),
//! a reading latency, weaker or stronger motors and joint PD gains the motors realize other
//! than commanded. The controller's own model stays the nominal one: the payload is unknown
//! to it, as on a robot.
//!
//! Every range is `[lo, hi]`, drawn uniformly per episode from the environment's domain stream
//! (separate from the stream of initial states, commands and pushes, so those stay the same
//! whatever the domain). The defaults are the nominal robot and draw nothing, so a
//! configuration without `[env.domain]` behaves exactly as before it existed. A range with
//! `lo == hi` is a fixed condition (e.g. a 3 kg payload in an evaluation), which the evaluation
//! variant keeps; a proper range is training randomization, which it turns off.

use locoref_control::types::NJ;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Mixed into an environment's seed for its domain stream.
const DOMAIN_STREAM: u64 = 0x0d03_a15e_ed0f_60b2;

/// The randomization ranges (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DomainConfig {
    /// Mass added to the trunk (kg; negative removes mass).
    pub added_mass: [f64; 2],
    /// Where the added mass sits relative to the trunk's centre of mass, per body axis x, y, z
    /// (m): the trunk's centre of mass moves by m_add·offset/(m_trunk + m_add).
    pub payload_offset_b: [[f64; 2]; 3],
    /// Reading latency (2 ms ticks) with `env.state = "estimated"`; replaces
    /// `env.sensors.latency_ticks` when set (not both 0).
    pub latency_ticks: [u32; 2],
    /// Scale of the torque each motor delivers (its torque constant), drawn per joint; the
    /// motor's torque limit scales with it.
    pub motor_strength: [f64; 2],
    /// Scale of the joint PD gains the motors realize (kp and kd alike), drawn per joint: the
    /// applied torque is τ_ff + s·(τ_cmd − τ_ff).
    pub joint_gain_scale: [f64; 2],
}

impl Default for DomainConfig {
    fn default() -> Self {
        Self {
            added_mass: [0.0, 0.0],
            payload_offset_b: [[0.0, 0.0]; 3],
            latency_ticks: [0, 0],
            motor_strength: [1.0, 1.0],
            joint_gain_scale: [1.0, 1.0],
        }
    }
}

/// One episode's draw of [`DomainConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeDomain {
    /// Mass added to the trunk (kg).
    pub added_mass: f64,
    /// Position of the added mass relative to the trunk's centre of mass, body frame (m).
    pub payload_offset_b: Vector3<f64>,
    /// Reading latency (ticks), if the domain sets one.
    pub latency_ticks: Option<u32>,
    /// Per-joint motor strength (paper joint order).
    pub motor_strength: [f64; NJ],
    /// Per-joint PD gain scale (paper joint order).
    pub joint_gain_scale: [f64; NJ],
}

impl Default for EpisodeDomain {
    fn default() -> Self {
        Self {
            added_mass: 0.0,
            payload_offset_b: Vector3::zeros(),
            latency_ticks: None,
            motor_strength: [1.0; NJ],
            joint_gain_scale: [1.0; NJ],
        }
    }
}

impl EpisodeDomain {
    /// Whether the motors are the nominal ones (strength and gains 1).
    pub fn nominal_motors(&self) -> bool {
        self.motor_strength.iter().all(|&s| s == 1.0)
            && self.joint_gain_scale.iter().all(|&s| s == 1.0)
    }

    /// The torque the motors apply for a command `tau_cmd` whose feed-forward part is
    /// `tau_ff`, each joint limited to its nominal limit `limits[j % 3]` times its strength.
    pub fn applied_torques(
        &self,
        tau_cmd: &[f64; NJ],
        tau_ff: &[f64; NJ],
        limits: &[f64; 3],
    ) -> [f64; NJ] {
        std::array::from_fn(|j| {
            let s = self.motor_strength[j];
            let tau = tau_ff[j] + self.joint_gain_scale[j] * (tau_cmd[j] - tau_ff[j]);
            let lim = s * limits[j % 3];
            if tau.is_finite() {
                (s * tau).clamp(-lim, lim)
            } else {
                0.0
            }
        })
    }
}

impl DomainConfig {
    /// Whether this is the default (the nominal robot: nothing drawn, nothing changed).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Checks each range (`lo <= hi`, finite, physically possible; latency at most
    /// `max_latency_ticks`, the readings buffer's length) and names the bad key.
    pub fn validate(&self, max_latency_ticks: u32) -> Result<(), String> {
        let range = |name: &str, r: [f64; 2]| -> Result<(), String> {
            if r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] {
                Ok(())
            } else {
                Err(format!(
                    "env.domain.{name} must be [lo, hi] with finite lo <= hi, got {r:?}"
                ))
            }
        };
        range("added_mass", self.added_mass)?;
        for (axis, r) in ["x", "y", "z"].iter().zip(self.payload_offset_b) {
            range(&format!("payload_offset_b ({axis})"), r)?;
        }
        range("motor_strength", self.motor_strength)?;
        range("joint_gain_scale", self.joint_gain_scale)?;
        if self.motor_strength[0] <= 0.0 || self.joint_gain_scale[0] < 0.0 {
            return Err(format!(
                "env.domain.motor_strength must be > 0 and joint_gain_scale >= 0, got {:?} and {:?}",
                self.motor_strength, self.joint_gain_scale
            ));
        }
        let [lo, hi] = self.latency_ticks;
        if lo > hi || hi > max_latency_ticks {
            return Err(format!(
                "env.domain.latency_ticks must be [lo, hi] with lo <= hi <= {}, got {:?}",
                max_latency_ticks, self.latency_ticks
            ));
        }
        Ok(())
    }

    /// The evaluation variant: fixed values (a condition of the world) kept, ranges (training
    /// randomization) back to their defaults.
    pub fn for_evaluation(&self) -> Self {
        let d = Self::default();
        let keep = |r: [f64; 2], nominal: [f64; 2]| if r[0] == r[1] { r } else { nominal };
        Self {
            added_mass: keep(self.added_mass, d.added_mass),
            payload_offset_b: if self.payload_offset_b.iter().all(|r| r[0] == r[1]) {
                self.payload_offset_b
            } else {
                d.payload_offset_b
            },
            latency_ticks: if self.latency_ticks[0] == self.latency_ticks[1] {
                self.latency_ticks
            } else {
                d.latency_ticks
            },
            motor_strength: keep(self.motor_strength, d.motor_strength),
            joint_gain_scale: keep(self.joint_gain_scale, d.joint_gain_scale),
        }
    }

    /// Draws one episode's domain from `rng` (a fixed value draws nothing).
    pub fn sample(&self, rng: &mut ChaCha8Rng) -> EpisodeDomain {
        let mut u = |r: [f64; 2]| {
            if r[0] < r[1] {
                rng.random_range(r[0]..=r[1])
            } else {
                r[0]
            }
        };
        let added_mass = u(self.added_mass);
        let o = self.payload_offset_b;
        let payload_offset_b = Vector3::new(u(o[0]), u(o[1]), u(o[2]));
        let motor_strength = std::array::from_fn(|_| u(self.motor_strength));
        let joint_gain_scale = std::array::from_fn(|_| u(self.joint_gain_scale));
        let [lo, hi] = self.latency_ticks;
        let latency_ticks = match (lo, hi) {
            (0, 0) => None,
            (lo, hi) if lo == hi => Some(lo),
            (lo, hi) => Some(rng.random_range(lo..=hi)),
        };
        EpisodeDomain {
            added_mass,
            payload_offset_b,
            latency_ticks,
            motor_strength,
            joint_gain_scale,
        }
    }
}

/// The domain stream of an environment seeded with `seed`.
pub fn domain_rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ DOMAIN_STREAM)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_draw_nothing_and_are_nominal() {
        let cfg = DomainConfig::default();
        let mut rng = domain_rng(3);
        let before = rng.clone();
        let d = cfg.sample(&mut rng);
        assert_eq!(d, EpisodeDomain::default());
        assert_eq!(
            rng, before,
            "the default domain must not consume the stream"
        );
        assert!(d.nominal_motors());
        assert!(
            cfg.validate(crate::config::MAX_SENSOR_LATENCY_TICKS)
                .is_ok()
                && cfg.is_default()
        );
    }

    #[test]
    fn draws_stay_in_their_ranges_and_repeat_with_the_seed() {
        let cfg = DomainConfig {
            added_mass: [-1.0, 5.0],
            payload_offset_b: [[-0.05, 0.05], [-0.03, 0.03], [0.0, 0.05]],
            latency_ticks: [0, 10],
            motor_strength: [0.8, 1.1],
            joint_gain_scale: [0.7, 1.3],
        };
        cfg.validate(crate::config::MAX_SENSOR_LATENCY_TICKS)
            .unwrap();
        let mut a = domain_rng(11);
        let mut b = domain_rng(11);
        let mut latencies = std::collections::BTreeSet::new();
        for _ in 0..200 {
            let d = cfg.sample(&mut a);
            assert_eq!(d, cfg.sample(&mut b));
            assert!((-1.0..=5.0).contains(&d.added_mass));
            assert!(d.payload_offset_b.z >= 0.0 && d.payload_offset_b.x.abs() <= 0.05);
            assert!(d.motor_strength.iter().all(|s| (0.8..=1.1).contains(s)));
            assert!(d.joint_gain_scale.iter().all(|s| (0.7..=1.3).contains(s)));
            latencies.insert(d.latency_ticks.unwrap());
        }
        assert_eq!(
            latencies.len(),
            11,
            "every latency 0..=10 is drawn: {latencies:?}"
        );
    }

    #[test]
    fn evaluation_keeps_conditions_and_drops_randomization() {
        let cfg = DomainConfig {
            added_mass: [3.0, 3.0],
            latency_ticks: [0, 10],
            motor_strength: [0.8, 1.1],
            ..DomainConfig::default()
        };
        let e = cfg.for_evaluation();
        assert_eq!(e.added_mass, [3.0, 3.0]);
        assert_eq!(e.latency_ticks, [0, 0]);
        assert_eq!(e.motor_strength, [1.0, 1.0]);
    }

    #[test]
    fn motors_scale_the_torque_and_its_limit_and_the_gains_scale_the_feedback() {
        let d = EpisodeDomain {
            motor_strength: [0.5; NJ],
            joint_gain_scale: [2.0; NJ],
            ..EpisodeDomain::default()
        };
        let limits = [23.7, 23.7, 45.43];
        let mut cmd = [0.0; NJ];
        let mut ff = [0.0; NJ];
        cmd[0] = 4.0; // ff 1 + feedback 3 -> 1 + 2·3 = 7, ×0.5 = 3.5
        ff[0] = 1.0;
        cmd[2] = 45.0; // knee, pure feedback -> 90 ×0.5 = 45 > 0.5·45.43: clamped
        cmd[4] = f64::NAN;
        let tau = d.applied_torques(&cmd, &ff, &limits);
        assert!((tau[0] - 3.5).abs() < 1e-12, "{tau:?}");
        assert!((tau[2] - 0.5 * 45.43).abs() < 1e-12, "{tau:?}");
        assert_eq!(tau[4], 0.0);
        // the nominal motors reproduce the command clamped to the limits
        let n = EpisodeDomain::default().applied_torques(&cmd, &ff, &limits);
        assert_eq!(n[0], 4.0);
        assert_eq!(n[2], 45.0);
    }

    #[test]
    fn bad_ranges_are_named() {
        let bad = DomainConfig {
            added_mass: [2.0, 1.0],
            ..DomainConfig::default()
        };
        assert!(bad
            .validate(crate::config::MAX_SENSOR_LATENCY_TICKS)
            .unwrap_err()
            .contains("added_mass"));
        let bad = DomainConfig {
            latency_ticks: [0, 40],
            ..DomainConfig::default()
        };
        assert!(bad
            .validate(crate::config::MAX_SENSOR_LATENCY_TICKS)
            .unwrap_err()
            .contains("latency_ticks"));
        let bad = DomainConfig {
            motor_strength: [0.0, 1.0],
            ..DomainConfig::default()
        };
        assert!(bad
            .validate(crate::config::MAX_SENSOR_LATENCY_TICKS)
            .unwrap_err()
            .contains("motor_strength"));
    }
}
