//! MuJoCo's stage timers: once enabled they measure every stage of a step, and the physics
//! they time is bit-identical to the untimed physics.

use locoref_model::stages::{enable_stage_timers, stage_durations, STAGES};
use locoref_model::{Go2Model, Go2Sim};
use nalgebra::{UnitQuaternion, Vector3};

/// The joint positions after a dropped, tilted robot's first 300 steps (contacts made and
/// broken on the way).
fn drop_and_settle(model: &Go2Model) -> (Vec<u64>, [f64; 15]) {
    let mut sim = Go2Sim::new(model);
    let quat = UnitQuaternion::from_euler_angles(0.3, -0.2, 0.1);
    let q = [
        0.1, 0.8, -1.6, -0.1, 0.9, -1.7, 0.0, 0.7, -1.5, 0.0, 0.9, -1.9,
    ];
    sim.reset(&Vector3::new(0.0, 0.0, 0.4), &quat, &q);
    for _ in 0..300 {
        sim.step();
    }
    let d = sim.mj_data();
    // SAFETY: qpos holds nq = 19 entries.
    let qpos = unsafe { std::slice::from_raw_parts(d.qpos, 19) };
    (
        qpos.iter().map(|x| x.to_bits()).collect(),
        stage_durations(d),
    )
}

#[test]
fn timed_steps_measure_their_stages_and_change_nothing() {
    let model = Go2Model::load_default().unwrap();
    let (untimed, _) = drop_and_settle(&model);
    enable_stage_timers();
    let (timed, stages) = drop_and_settle(&model);
    assert_eq!(untimed, timed, "timing changed the physics");
    let at = |name: &str| stages[STAGES.iter().position(|s| *s == name).unwrap()];
    assert!(at("step") > 0.0, "{stages:?}");
    // a step's stages lie inside it
    for name in ["forward", "position", "velocity", "constraint", "advance"] {
        assert!(
            at(name) > 0.0 && at(name) <= at("step"),
            "{name}: {stages:?}"
        );
    }
    assert!(
        at("forward") + at("advance") <= at("step") * 1.0001,
        "{stages:?}"
    );
}
