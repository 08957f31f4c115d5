//! The 500 Hz hot path on a heightfield (locoref's sphere–heightfield collision inside
//! mj_step) performs no heap allocation after construction, as on the plane.

use locoref_control::{Command, References};
use locoref_env::episode::Plant;
use locoref_env::SimConfig;
use locoref_model::{Go2Model, Heightfield};
use locoref_test_support::alloc::allocations;
use rand::SeedableRng;

locoref_test_support::counting_allocator!();

#[test]
fn plant_tick_on_a_heightfield_does_not_allocate() {
    // 4 cm cells over ±4 m (the robot walks 2.2 m) with 1 cm of relief: several triangles
    // under every foot
    let mut hf = Heightfield::flat(201, 201, 4.0, 4.0);
    for (i, h) in hf.heights.iter_mut().enumerate() {
        *h = 0.005 * (1.0 + ((i * 7919) % 97) as f64 / 48.0 - 1.0);
    }
    let model = Go2Model::load_heightfield(&hf).unwrap();
    let cfg = SimConfig::default();
    let mut plant = Plant::new(&model, &cfg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    plant.reset_random(&cfg, &mut rng, 0.0);
    let cmd = Command {
        vx: 0.8,
        vy: 0.0,
        yaw_rate: 0.0,
    };
    let refs = References::neutral(125.0, 0.005);
    // Warm up through stance and swing of every leg.
    for _ in 0..400 {
        plant.tick(&cmd, &refs);
    }
    let before = allocations();
    for _ in 0..1000 {
        plant.tick(&cmd, &refs);
    }
    let after = allocations();
    assert_eq!(
        after - before,
        0,
        "{} allocations in 1000 ticks",
        after - before
    );
    let fall = plant.fall_reason(&cfg);
    assert!(
        fall.is_none(),
        "{fall:?} at z {}",
        plant.sim.state().pos_w.z
    );
    assert!(
        plant.sim.mj_data().ncon > 0,
        "the feet touch the heightfield"
    );
}
