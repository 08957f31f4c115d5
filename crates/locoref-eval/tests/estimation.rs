//! The estimator-accuracy measurement: one row per condition, errors that are small in a
//! nominal trot and grow with an (unfelt) velocity jump.

use locoref_eval::estimation::{accuracy_table, estimator_accuracy, AccuracySpec};
use locoref_rl::LocorefConfig;

#[test]
fn nominal_errors_are_small_and_a_push_raises_them() {
    let model = locoref_model::Go2Model::load_default().unwrap();
    let spec = AccuracySpec {
        magnitudes: vec![1.0],
        episodes: 1,
        duration: 4.0,
        ..Default::default()
    };
    let rows = estimator_accuracy(&model, &LocorefConfig::default(), None, &spec).unwrap();
    assert_eq!(rows.len(), 7);
    let nominal = &rows[0];
    assert_eq!(
        (nominal.condition.as_str(), nominal.survived),
        ("nominal", 1)
    );
    assert!(nominal.velocity_rms < 0.1, "{nominal:?}");
    assert!(nominal.height_max < 0.02, "{nominal:?}");
    assert!(nominal.velocity_rms_after_push.is_none());
    let left = rows.iter().find(|r| r.condition == "left").unwrap();
    let after = left.velocity_rms_after_push.unwrap();
    assert!(after > nominal.velocity_rms && after < 1.0, "{left:?}");
    let table = accuracy_table(&rows);
    assert_eq!(table.lines().count(), 2 + rows.len());
    let bad = AccuracySpec {
        magnitudes: vec![-1.0],
        ..spec
    };
    assert!(estimator_accuracy(&model, &LocorefConfig::default(), None, &bad).is_err());
}
