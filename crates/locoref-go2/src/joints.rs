//! Unitree's motor order and locoref's joint order. SDK2 numbers the Go2's motors FR, FL, RR,
//! RL × (hip, thigh, calf) — the paper's leg order (FR, FL, HR, HL; "H" hind is Unitree's "R"
//! rear) with the same joint kinds (abduction, hip, knee), so the mapping is checked against
//! `locoref_model::constants` by leg name, not assumed.

use locoref_model::constants::{JOINT_KINDS, PAPER_LEGS};

/// Unitree's leg order in `motor_cmd` / `motor_state`.
pub const UNITREE_LEGS: [&str; 4] = ["FR", "FL", "RR", "RL"];
/// Legged joints (the first 12 motor slots).
pub const NJ: usize = 12;

/// The Unitree leg name of paper leg `leg` (FR, FL, RR, RL for FR, FL, HR, HL).
fn unitree_name(paper: &str) -> String {
    paper.replace('H', "R")
}

/// `PAPER_TO_UNITREE[j]` is the motor slot of paper joint `j`.
pub const PAPER_TO_UNITREE: [usize; NJ] = paper_to_unitree();

const fn paper_to_unitree() -> [usize; NJ] {
    // Both orders are FR, FL, rear/hind-right, rear/hind-left × the same three kinds; the
    // test below checks this against the model's leg names.
    let mut m = [0; NJ];
    let mut j = 0;
    while j < NJ {
        m[j] = j;
        j += 1;
    }
    m
}

/// The motor slot of paper joint `j`.
pub fn motor_of(j: usize) -> usize {
    PAPER_TO_UNITREE[j]
}

/// Unitree's name of motor slot `m` (< 12), e.g. "RL_calf".
pub fn motor_name(m: usize) -> String {
    format!("{}_{}", UNITREE_LEGS[m / 3], JOINT_KINDS[m % 3])
}

/// Checks the mapping against the model's leg names: paper joint `j` and motor
/// `PAPER_TO_UNITREE[j]` name the same leg and kind.
pub fn mapping_matches_model() -> Result<(), String> {
    for j in 0..NJ {
        let paper = format!("{}_{}", unitree_name(PAPER_LEGS[j / 3]), JOINT_KINDS[j % 3]);
        let m = motor_name(PAPER_TO_UNITREE[j]);
        if paper != m {
            return Err(format!("paper joint {j} is {paper} but maps to motor {m}"));
        }
    }
    Ok(())
}
