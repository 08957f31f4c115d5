//! The 25-D structured action (paper Table I) and its decoding to [`References`].
//!
//! Layout, leg order FR, FL, HR, HL: 0–1 body v_x, v_y residual (±0.5 m/s, body frame);
//! 2 yaw-rate residual (±0.3 rad/s); 3–14 stance forces (f_x, f_y ∈ ±50 N, f_z ∈ [0, 250] N,
//! heading frame) per leg; 15–22 foothold offsets (x, y ∈ ±0.5 m, heading frame) per leg;
//! 23 body-height residual (±0.05 m); 24 phase increment ([0, 0.01] per tick).
//! Entries are clipped to [−1, 1]; the zero action decodes to the backbone's neutral references.

use crate::config::ActionGroup;
use locoref_control::References;
use nalgebra::{Vector2, Vector3};

/// Action dimension.
pub const ACTION_DIM: usize = 25;
/// Indices of the vertical force channels (excluded from the action-magnitude penalty).
pub const FZ_CHANNELS: [usize; 4] = [5, 8, 11, 14];
/// Phase-increment channel.
pub const PHASE_CHANNEL: usize = 24;

/// Decoded physical ranges (Table I).
pub mod range {
    /// Body-velocity residual half-range (m/s).
    pub const VEL: f64 = 0.5;
    /// Yaw-rate residual half-range (rad/s).
    pub const YAW_RATE: f64 = 0.3;
    /// Tangential force half-range (N).
    pub const F_XY: f64 = 50.0;
    /// Normal-force upper bound (N); range [0, F_Z_MAX].
    pub const F_Z_MAX: f64 = 250.0;
    /// Foothold offset half-range (m).
    pub const FOOTHOLD: f64 = 0.5;
    /// Height residual half-range (m).
    pub const HEIGHT: f64 = 0.05;
    /// Phase increment upper bound per tick; range [0, PHASE_MAX].
    pub const PHASE_MAX: f64 = 0.01;
}

/// A non-finite action entry.
#[derive(Debug, Clone, PartialEq)]
pub struct NonFiniteAction {
    /// Action channel index.
    pub channel: usize,
    /// The offending value.
    pub value: f32,
}

/// Human-readable name of an action channel.
pub fn channel_name(i: usize) -> String {
    const LEGS: [&str; 4] = ["FR", "FL", "HR", "HL"];
    match i {
        0 => "body v_x residual".into(),
        1 => "body v_y residual".into(),
        2 => "yaw-rate residual".into(),
        3..=14 => format!(
            "{} force f_{}",
            LEGS[(i - 3) / 3],
            ["x", "y", "z"][(i - 3) % 3]
        ),
        15..=22 => format!(
            "{} foothold offset {}",
            LEGS[(i - 15) / 2],
            ["x", "y"][(i - 15) % 2]
        ),
        23 => "body-height residual".into(),
        24 => "phase increment".into(),
        _ => format!("channel {i} (out of range)"),
    }
}

/// The channels of an action group.
pub fn group_channels(g: ActionGroup) -> std::ops::Range<usize> {
    match g {
        ActionGroup::BodyVelocity => 0..3,
        ActionGroup::Force => 3..15,
        ActionGroup::Foothold => 15..23,
        ActionGroup::Height => 23..24,
        ActionGroup::Cadence => 24..25,
    }
}

/// Clips `raw` into `out` and overwrites ablated groups with their neutral value (0 for every
/// group: it decodes to zero residuals, f = (0, 0, 125 N) and δθ = 0.005). A non-finite entry
/// is an error naming the channel.
pub fn sanitize(
    raw: &[f32],
    ablations: &[ActionGroup],
    out: &mut [f64; ACTION_DIM],
) -> Result<(), NonFiniteAction> {
    debug_assert_eq!(raw.len(), ACTION_DIM);
    for (i, (&a, o)) in raw.iter().zip(out.iter_mut()).enumerate() {
        if !a.is_finite() {
            return Err(NonFiniteAction {
                channel: i,
                value: a,
            });
        }
        *o = (a as f64).clamp(-1.0, 1.0);
    }
    for &g in ablations {
        for i in group_channels(g) {
            out[i] = 0.0;
        }
    }
    Ok(())
}

/// Decodes a clipped action into the controller's references (Table I).
pub fn decode(a: &[f64; ACTION_DIM]) -> References {
    let mut r = References::neutral(125.0, 0.005);
    r.vel_residual_b = Vector2::new(a[0], a[1]) * range::VEL;
    r.yaw_rate_residual = a[2] * range::YAW_RATE;
    for leg in 0..4 {
        let k = 3 + 3 * leg;
        r.stance_force_h[leg] = Vector3::new(
            a[k] * range::F_XY,
            a[k + 1] * range::F_XY,
            0.5 * (a[k + 2] + 1.0) * range::F_Z_MAX,
        );
        let k = 15 + 2 * leg;
        r.foothold_residual_h[leg] = Vector2::new(a[k], a[k + 1]) * range::FOOTHOLD;
    }
    r.height_residual = a[23] * range::HEIGHT;
    r.phase_increment = 0.5 * (a[24] + 1.0) * range::PHASE_MAX;
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn filled(v: f64) -> [f64; ACTION_DIM] {
        [v; ACTION_DIM]
    }

    #[test]
    fn decode_each_group_at_minus_one_zero_plus_one() {
        let lo = decode(&filled(-1.0));
        let mid = decode(&filled(0.0));
        let hi = decode(&filled(1.0));
        assert_eq!(lo.vel_residual_b, Vector2::new(-0.5, -0.5));
        assert_eq!(mid.vel_residual_b, Vector2::zeros());
        assert_eq!(hi.vel_residual_b, Vector2::new(0.5, 0.5));
        assert_eq!(
            (
                lo.yaw_rate_residual,
                mid.yaw_rate_residual,
                hi.yaw_rate_residual
            ),
            (-0.3, 0.0, 0.3)
        );
        for leg in 0..4 {
            assert_eq!(lo.stance_force_h[leg], Vector3::new(-50.0, -50.0, 0.0));
            assert_eq!(mid.stance_force_h[leg], Vector3::new(0.0, 0.0, 125.0));
            assert_eq!(hi.stance_force_h[leg], Vector3::new(50.0, 50.0, 250.0));
            assert_eq!(lo.foothold_residual_h[leg], Vector2::new(-0.5, -0.5));
            assert_eq!(mid.foothold_residual_h[leg], Vector2::zeros());
            assert_eq!(hi.foothold_residual_h[leg], Vector2::new(0.5, 0.5));
        }
        assert_eq!(
            (lo.height_residual, mid.height_residual, hi.height_residual),
            (-0.05, 0.0, 0.05)
        );
        assert_eq!(
            (lo.phase_increment, mid.phase_increment, hi.phase_increment),
            (0.0, 0.005, 0.01)
        );
        // The zero action is the backbone.
        assert_eq!(mid, References::neutral(125.0, 0.005));
    }

    #[test]
    fn per_leg_channels_land_on_the_right_leg() {
        let mut a = filled(0.0);
        a[3 + 3 * 2 + 1] = 1.0; // HR f_y
        a[15 + 2 * 3] = -1.0; // HL foothold x
        let r = decode(&a);
        assert_eq!(r.stance_force_h[2], Vector3::new(0.0, 50.0, 125.0));
        assert_eq!(r.stance_force_h[0], Vector3::new(0.0, 0.0, 125.0));
        assert_eq!(r.foothold_residual_h[3], Vector2::new(-0.5, 0.0));
        assert_eq!(channel_name(10), "HR force f_y");
        assert_eq!(channel_name(21), "HL foothold offset x");
        assert_eq!(FZ_CHANNELS.map(channel_name)[3], "HL force f_z");
    }

    #[test]
    fn out_of_range_entries_are_clipped_and_non_finite_are_errors() {
        let mut raw = [0.0f32; ACTION_DIM];
        raw[0] = 7.0;
        raw[24] = -3.0;
        let mut out = [0.0; ACTION_DIM];
        sanitize(&raw, &[], &mut out).unwrap();
        assert_eq!((out[0], out[24]), (1.0, -1.0));
        raw[17] = f32::NAN;
        let e = sanitize(&raw, &[], &mut out).unwrap_err();
        assert_eq!(e.channel, 17);
        raw[17] = f32::INFINITY;
        assert_eq!(sanitize(&raw, &[], &mut out).unwrap_err().channel, 17);
    }

    #[test]
    fn ablation_masks_overwrite_exactly_their_group_with_neutral() {
        let raw = [0.7f32; ACTION_DIM];
        let all = [
            (ActionGroup::BodyVelocity, 0..3),
            (ActionGroup::Force, 3..15),
            (ActionGroup::Foothold, 15..23),
            (ActionGroup::Height, 23..24),
            (ActionGroup::Cadence, 24..25),
        ];
        for (g, chans) in all {
            let mut out = [0.0; ACTION_DIM];
            sanitize(&raw, &[g], &mut out).unwrap();
            for i in 0..ACTION_DIM {
                let want = if chans.contains(&i) {
                    0.0
                } else {
                    0.7f32 as f64
                };
                assert_eq!(out[i], want, "{g:?} channel {i}");
            }
        }
        let mut out = [0.0; ACTION_DIM];
        sanitize(&raw, &[ActionGroup::Force, ActionGroup::Cadence], &mut out).unwrap();
        let r = decode(&out);
        assert_eq!(r.stance_force_h[1], Vector3::new(0.0, 0.0, 125.0));
        assert_eq!(r.phase_increment, 0.005);
        assert_ne!(r.height_residual, 0.0);
    }
}
