//! The typed configuration (`configs/paper.toml` holds the paper's values).

use locoref_control::ControllerConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Episode initialization and survival parameters (paper Sec. III-B/C).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitConfig {
    /// Half-width of the uniform spawn-height perturbation (m).
    pub spawn_height_range: f64,
    /// Half-width of the uniform initial roll and pitch (rad).
    pub roll_pitch_range: f64,
    /// Half-width of the uniform initial yaw (rad).
    pub yaw_range: f64,
    /// Half-width of the uniform initial joint-angle perturbation about the nominal stance (rad).
    pub joint_range: f64,
    /// Clearance of the lowest foot above the floor at spawn (m).
    pub foot_clearance: f64,
}

impl Default for InitConfig {
    fn default() -> Self {
        Self {
            spawn_height_range: 0.03,
            roll_pitch_range: 0.05,
            yaw_range: std::f64::consts::PI,
            joint_range: 0.1,
            foot_clearance: 0.002,
        }
    }
}

/// Survival / termination criteria (paper Sec. III-C).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TerminationConfig {
    /// Base contact force above which the robot has fallen (N).
    pub max_base_contact_force: f64,
    /// Roll magnitude above which the robot has fallen (rad).
    pub max_roll: f64,
    /// Pitch magnitude above which the robot has fallen (rad).
    pub max_pitch: f64,
}

impl Default for TerminationConfig {
    fn default() -> Self {
        Self {
            max_base_contact_force: 1.0,
            max_roll: 0.8,
            max_pitch: 1.0,
        }
    }
}

/// The whole locoref configuration.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocorefConfig {
    /// The model-based backbone.
    pub controller: ControllerConfig,
    /// Episode initialization.
    pub init: InitConfig,
    /// Termination criteria.
    pub termination: TerminationConfig,
}

impl LocorefConfig {
    /// Parses a TOML configuration; unknown keys are errors that name the key.
    pub fn from_toml_str(text: &str) -> Result<Self, String> {
        let cfg: Self = toml::from_str(text).map_err(|e| e.to_string())?;
        cfg.controller.gait.validate()?;
        Ok(cfg)
    }

    /// Loads a TOML configuration file.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read config {}: {e}", path.display()))?;
        Self::from_toml_str(&text).map_err(|e| format!("invalid config {}: {e}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_toml_equals_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper.toml");
        let cfg = LocorefConfig::load(&path).unwrap();
        assert_eq!(cfg, LocorefConfig::default());
        assert_eq!(cfg.controller.planner.p_max, 0.30);
        assert_eq!(cfg.controller.wbic.mu, 0.45);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let e = LocorefConfig::from_toml_str("[controller.wbic]\nmuu = 0.4\n").unwrap_err();
        assert!(e.contains("muu"), "{e}");
        let e = LocorefConfig::from_toml_str("[controller.gait]\nduty = 1.5\n").unwrap_err();
        assert!(e.contains("duty"), "{e}");
        let e = LocorefConfig::from_toml_str("[controller.gait]\ndt = \"fast\"\n").unwrap_err();
        assert!(e.contains("dt"), "{e}");
        let partial =
            LocorefConfig::from_toml_str("[controller.body]\nnominal_height = 0.3\n").unwrap();
        assert_eq!(partial.controller.body.nominal_height, 0.3);
        assert_eq!(partial.controller.body.max_position_error, 0.1);
    }
}
