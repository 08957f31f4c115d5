mod common;

use locoref_eval::grid::{fnv1a64, splitmix64};
use locoref_eval::{episode_seed, CellSpec, Direction, EvalError, ExtensionSpec, GridSpec};
use std::collections::HashSet;

#[test]
fn direction_vectors_follow_body_frame() {
    assert_eq!(Direction::Forward.unit_vector(), [1.0, 0.0, 0.0]);
    assert_eq!(Direction::Backward.unit_vector(), [-1.0, 0.0, 0.0]);
    assert_eq!(Direction::Left.unit_vector(), [0.0, 1.0, 0.0]);
    assert_eq!(Direction::Right.unit_vector(), [0.0, -1.0, 0.0]);
    assert_eq!(Direction::Up.unit_vector(), [0.0, 0.0, 1.0]);
    assert_eq!(Direction::Down.unit_vector(), [0.0, 0.0, -1.0]);
    for (i, d) in Direction::ALL.into_iter().enumerate() {
        assert_eq!(d.index(), i);
        assert_eq!(d.name().parse::<Direction>().unwrap(), d);
        assert_eq!(d.short_label().parse::<Direction>().unwrap(), d);
    }
    assert!("sideways".parse::<Direction>().is_err());
}

#[test]
fn dv_b_scales_unit_vector_and_undisturbed_is_zero() {
    assert_eq!(
        CellSpec::new(Direction::Right, 2.5).dv_b(),
        [0.0, -2.5, 0.0]
    );
    assert_eq!(CellSpec::new(Direction::Up, 1.5).dv_b(), [0.0, 0.0, 1.5]);
    assert_eq!(CellSpec::undisturbed().dv_b(), [0.0; 3]);
}

#[test]
fn paper_preset_is_the_60_cell_protocol() {
    let g = GridSpec::paper();
    g.validate().unwrap();
    assert_eq!(g.directions, Direction::ALL.to_vec());
    assert_eq!(
        g.magnitudes,
        vec![0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0]
    );
    assert_eq!(g.episodes_per_cell, 100);
    assert!(g.include_undisturbed);
    assert_eq!(g.num_grid_cells(), 60);
    assert_eq!(g.grid_cells().len(), 60);
    assert_eq!(g.grid_cells()[10], CellSpec::new(Direction::Backward, 0.5));
    assert_eq!(g.extension_magnitudes(), vec![5.5, 6.0, 6.5, 7.0, 7.5, 8.0]);
    assert_eq!(g.undisturbed_cell(), Some(CellSpec::undisturbed()));
}

#[test]
fn quick_preset_is_small() {
    let g = GridSpec::quick();
    g.validate().unwrap();
    assert_eq!(g.num_grid_cells(), 24);
    assert_eq!(g.episodes_per_cell, 10);
    assert_eq!(g.extension_magnitudes(), vec![5.0, 6.0]);
}

#[test]
fn validation_names_the_bad_field() {
    let check = |g: GridSpec, field: &str| match g.validate() {
        Err(EvalError::InvalidGrid { field: f, .. }) => assert_eq!(f, field),
        other => panic!("expected InvalidGrid({field}), got {other:?}"),
    };
    let base = GridSpec::quick();
    let mut g = base.clone();
    g.directions.push(Direction::Left);
    check(g, "directions");
    let mut g = base.clone();
    g.magnitudes = vec![1.0, 3.0, 2.0];
    check(g, "magnitudes[2]");
    let mut g = base.clone();
    g.magnitudes = vec![0.0, 1.0];
    check(g, "magnitudes[0]");
    let mut g = base.clone();
    g.episodes_per_cell = 0;
    check(g, "episodes_per_cell");
    let mut g = base.clone();
    g.extension = Some(ExtensionSpec {
        step: 0.5,
        max: 4.0,
    });
    check(g, "extension.max");
    let mut g = base;
    g.extension = Some(ExtensionSpec {
        step: 0.0,
        max: 6.0,
    });
    check(g, "extension.step");
}

#[test]
fn splitmix64_and_fnv1a64_match_reference_values() {
    // SplitMix64 stream from state 0: outputs are mix(k * golden) for k = 1, 2, 3.
    assert_eq!(splitmix64(0), 0xE220_A839_7B1D_CDAF);
    assert_eq!(splitmix64(0x9E37_79B9_7F4A_7C15), 0x6E78_9E6A_A1B9_65F4);
    assert_eq!(splitmix64(0x3C6E_F372_FE94_F82A), 0x06C4_5D18_8009_454F);
    assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
    assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
}

#[test]
fn episode_seed_is_the_documented_hash() {
    let cell = CellSpec::new(Direction::Left, 4.0);
    // key = (3 << 32) | 4000
    assert_eq!(cell.key(), (3u64 << 32) | 4000);
    assert_eq!(CellSpec::undisturbed().key(), 0);
    let expected = splitmix64(splitmix64(splitmix64(7) ^ fnv1a64(b"seed1")) ^ 42);
    assert_eq!(episode_seed(7, "seed1", 42), expected);
}

#[test]
fn episode_seeds_differ_across_every_input() {
    let mut seen = HashSet::new();
    for inst in ["seed0", "seed1"] {
        for base in [0u64, 1] {
            for e in 0..1000 {
                assert!(seen.insert(episode_seed(base, inst, e)));
            }
        }
    }
}
