//! The 500 Hz hot path (state read, dynamics snapshot, controller tick, torques, mj_step)
//! performs no heap allocation after construction.

use locoref_control::{Command, References};
use locoref_env::episode::Plant;
use locoref_env::LocorefConfig;
use locoref_model::Go2Model;
use rand::SeedableRng;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn plant_tick_does_not_allocate() {
    let model = Go2Model::load_default().unwrap();
    let cfg = LocorefConfig::default();
    let mut plant = Plant::new(&model, &cfg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    plant.reset_random(&cfg, &mut rng, 0.0);
    let cmd = Command {
        vx: 0.8,
        vy: 0.1,
        yaw_rate: 0.1,
    };
    let refs = References::neutral(125.0, 0.005);
    // Warm up through stance and swing of every leg.
    for _ in 0..400 {
        plant.tick(&cmd, &refs);
    }
    let before = ALLOCS.load(Ordering::SeqCst);
    for _ in 0..1000 {
        plant.tick(&cmd, &refs);
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert_eq!(
        after - before,
        0,
        "{} allocations in 1000 ticks",
        after - before
    );
    assert!(plant.fall_reason(&cfg).is_none());
}
