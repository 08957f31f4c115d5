//! The protocol's simulation side on the real environment: a tiny grid is deterministic and
//! the backbone survives a small push.

use locoref_env::LocorefConfig;
use locoref_eval::env_runner::{ControllerKind, EnvRunner};
use locoref_eval::grid::{Direction, GridSpec};
use locoref_eval::runner::run_grid;
use locoref_model::Go2Model;

#[test]
fn a_tiny_grid_on_the_backbone_is_deterministic_and_survives_small_pushes() {
    let model = Go2Model::load_default().unwrap();
    let runner = EnvRunner::new(&model, &LocorefConfig::default(), ControllerKind::Backbone);
    let grid = GridSpec {
        directions: vec![Direction::Forward, Direction::Left],
        magnitudes: vec![0.5],
        episodes_per_cell: 2,
        include_undisturbed: false,
        extension: None,
    };
    let dir = std::env::temp_dir().join(format!("locoref-envrunner-{}", std::process::id()));
    let a = run_grid(&runner, &grid, "backbone", 3, &dir.join("a"), 2, |_, _| {}).unwrap();
    let b = run_grid(&runner, &grid, "backbone", 3, &dir.join("b"), 1, |_, _| {}).unwrap();
    assert_eq!(a, b);
    for c in &a.cells {
        assert_eq!(c.survived, 2, "{c:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sharing_the_pre_disturbance_prefix_gives_the_same_episodes() {
    use locoref_eval::grid::{episode_seed, CellSpec};
    use locoref_eval::runner::EpisodeRunner;
    let model = Go2Model::load_default().unwrap();
    let cfg = LocorefConfig::default();
    let shared = EnvRunner::new(&model, &cfg, ControllerKind::Backbone);
    let whole = EnvRunner::new(&model, &cfg, ControllerKind::Backbone).with_prefix_sharing(false);
    let cells = [
        CellSpec::new(Direction::Forward, 1.0),
        CellSpec::new(Direction::Up, 5.0),
        CellSpec::new(Direction::Left, 4.5),
        CellSpec::undisturbed(),
    ];
    let mut falls = 0;
    for episode in 0..2 {
        let seed = episode_seed(5, "backbone", episode);
        for cell in &cells {
            let a = shared.run(cell, seed);
            let b = whole.run(cell, seed);
            assert_eq!(a, b, "{cell:?} episode {episode}");
            falls += usize::from(!a.survived);
        }
    }
    // One snapshot per seed, reused by every cell; the large pushes exercise the fall path.
    assert_eq!(shared.cached_prefixes(), 2);
    assert_eq!(whole.cached_prefixes(), 0);
    assert!(falls >= 2, "{falls} falls");
}
