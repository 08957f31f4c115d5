//! Go2 robot constants in one place: leg-order mapping, hip offsets, heights, limits.

/// Paper leg order: front-right, front-left, hind-right, hind-left.
pub const PAPER_LEGS: [&str; 4] = ["FR", "FL", "HR", "HL"];
/// MuJoCo Menagerie leg order (and our MJCF's body order): FL, FR, RL, RR.
pub const MJ_LEGS: [&str; 4] = ["FL", "FR", "RL", "RR"];
/// `PAPER_TO_MJ[paper_leg]` is the MuJoCo leg index of that leg (FR→1, FL→0, HR→3, HL→2).
pub const PAPER_TO_MJ: [usize; 4] = [1, 0, 3, 2];
/// `MJ_TO_PAPER[mj_leg]` is the paper leg index of that MuJoCo leg (the inverse permutation).
pub const MJ_TO_PAPER: [usize; 4] = [1, 0, 3, 2];
/// Joint names within a leg, in order: abduction, hip (thigh), knee (calf).
pub const JOINT_KINDS: [&str; 3] = ["hip", "thigh", "calf"];

/// MuJoCo index (0..12) of the paper's joint `j` (0..12, `3·leg + kind`).
pub const fn paper_joint_to_mj(j: usize) -> usize {
    3 * PAPER_TO_MJ[j / 3] + j % 3
}

/// Paper index (0..12) of MuJoCo joint `j`.
pub const fn mj_joint_to_paper(j: usize) -> usize {
    3 * MJ_TO_PAPER[j / 3] + j % 3
}

/// Hip (abduction-joint) positions in the base frame, paper order (m).
pub const HIP_POS_B: [[f64; 3]; 4] = [
    [0.1934, -0.0465, 0.0],
    [0.1934, 0.0465, 0.0],
    [-0.1934, -0.0465, 0.0],
    [-0.1934, 0.0465, 0.0],
];
/// Lateral thigh offset from the abduction axis (m).
pub const THIGH_OFFSET_Y: f64 = 0.0955;
/// Thigh and calf lengths (m).
pub const LINK_LENGTH: f64 = 0.213;
/// Foot sphere radius (m).
pub const FOOT_RADIUS: f64 = 0.022;
/// Nominal stance height of the base origin (paper: 0.32 m).
pub const NOMINAL_HEIGHT: f64 = 0.32;
/// Actuator torque limits per joint kind [abduction, hip, knee] (N·m).
pub const TORQUE_LIMITS: [f64; 3] = [23.7, 23.7, 45.43];
/// Total mass of the reference model (kg).
pub const TOTAL_MASS: f64 = 15.206408;
/// Gravity (m/s²).
pub const GRAVITY: f64 = 9.81;

/// Nominal (hip, knee) angles for the foot straight under the thigh joint at `height` (rad).
pub fn nominal_leg_angles(height: f64) -> (f64, f64) {
    let h = (height - FOOT_RADIUS).clamp(0.05, 2.0 * LINK_LENGTH - 1e-6);
    let c = h / (2.0 * LINK_LENGTH);
    let a = c.acos();
    (a, -2.0 * a)
}

/// Nominal foot positions (under each thigh joint) in the base frame, paper order (m): the
/// footstep planner's hip offsets p_hip,ℓ^b.
pub fn hip_offsets_b() -> [[f64; 3]; 4] {
    let mut out = HIP_POS_B;
    for (leg, p) in out.iter_mut().enumerate() {
        let side = if leg % 2 == 0 { -1.0 } else { 1.0 };
        p[1] += side * THIGH_OFFSET_Y;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leg_mapping_is_a_consistent_permutation() {
        for p in 0..4 {
            assert_eq!(MJ_TO_PAPER[PAPER_TO_MJ[p]], p);
            assert_eq!(
                PAPER_LEGS[p].replace('H', "R"),
                MJ_LEGS[PAPER_TO_MJ[p]].to_string()
            );
        }
        for j in 0..12 {
            assert_eq!(mj_joint_to_paper(paper_joint_to_mj(j)), j);
        }
        // Paper joint 0 is FR abduction, which is MuJoCo joint 3.
        assert_eq!(paper_joint_to_mj(0), 3);
        assert_eq!(paper_joint_to_mj(11), 3 * 2 + 2);
    }

    #[test]
    fn hip_offsets_have_paper_sides() {
        let h = hip_offsets_b();
        // FR and HR on the right (y < 0), FL and HL on the left; front legs at x > 0.
        assert!(h[0][1] < 0.0 && h[2][1] < 0.0 && h[1][1] > 0.0 && h[3][1] > 0.0);
        assert!(h[0][0] > 0.0 && h[1][0] > 0.0 && h[2][0] < 0.0 && h[3][0] < 0.0);
        assert!((h[1][1] - 0.142).abs() < 1e-12);
    }

    #[test]
    fn nominal_angles_reach_nominal_height() {
        let (hip, knee) = nominal_leg_angles(NOMINAL_HEIGHT);
        let z = LINK_LENGTH * hip.cos() + LINK_LENGTH * (hip + knee).cos() + FOOT_RADIUS;
        assert!((z - NOMINAL_HEIGHT).abs() < 1e-12, "{z}");
    }
}
