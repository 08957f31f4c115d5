//! Evaluation jobs as every front end runs them: the options of `locoref eval` as plain data
//! ([`EvalRequest`], built by the CLI and by Python alike), the job, its progress handed to an
//! observer, its figures written to a JSON file; nothing printed.

use locoref_env::config::DisturbanceMode;
use locoref_eval::controller::ControllerRef;
use locoref_eval::job::{self, EvalEvent, EvalJob, EvalOutcome};
use locoref_eval::recovery::RecoveryConfig;
use locoref_eval::{EvalError, Shard};
use locoref_rl::LocorefConfig;
use std::path::{Path, PathBuf};

/// The disturbance-survival protocol's options (`locoref eval`'s flags, `locoref.evaluate`'s
/// keywords): one definition, so that the two front ends cannot drift apart.
#[derive(Debug, Clone)]
pub struct EvalRequest {
    /// The controllers: one, or several policies as the instances of one result set.
    pub controllers: Vec<ControllerRef>,
    /// Name of the result set (default: backbone, mpc_wbic, proposed or policy).
    pub name: Option<String>,
    /// Grid preset: `paper` or `quick`.
    pub grid: String,
    /// Episodes per cell (overrides the preset).
    pub episodes: Option<u32>,
    /// Skip the c50 extension beyond the largest magnitude.
    pub no_extension: bool,
    /// Output folder.
    pub out: PathBuf,
    /// Instance name of a single controller.
    pub instance: Option<String>,
    /// Base seed of the episode seeds.
    pub seed: u64,
    /// Worker threads (`None`: all cores).
    pub threads: Option<usize>,
    /// Undisturbed full trajectories for the nominal characteristics.
    pub nominal: u32,
    /// How the disturbance is applied.
    pub disturbance: DisturbanceMode,
    /// Direction set: `cardinal`, `horizontal:N` or body-frame vectors `x,y,z;…` (`None`:
    /// cardinal).
    pub directions: Option<String>,
    /// Force-pulse durations (s) of a duration sweep (empty: one evaluation).
    pub durations: Vec<f64>,
    /// Measure the return to the commanded motion in every surviving episode.
    pub recovery: bool,
    /// The ground in its short spelling (`plane`, `rough:A`, `slope:D`, `steps:H`;
    /// [`locoref_env::terrain::spec_overrides`]): its `terrain.*` overrides come before `sets`.
    pub terrain: Option<String>,
    /// `key=value` configuration overrides.
    pub sets: Vec<String>,
    /// Configuration file (TOML).
    pub config: Option<PathBuf>,
    /// Run only this share of the episodes.
    pub shard: Option<Shard>,
    /// Eval folders whose cells and shard shares are imported first.
    pub merge: Vec<PathBuf>,
}

impl EvalRequest {
    /// `controllers` into `out` with `locoref eval`'s defaults (the paper grid, seed 0, five
    /// nominal trajectories, the velocity jump of eq. 10).
    pub fn new(controllers: Vec<ControllerRef>, out: PathBuf) -> Self {
        EvalRequest {
            controllers,
            name: None,
            grid: "paper".into(),
            episodes: None,
            no_extension: false,
            out,
            instance: None,
            seed: 0,
            threads: None,
            nominal: 5,
            disturbance: DisturbanceMode::VelocityJump,
            directions: None,
            durations: Vec::new(),
            recovery: false,
            terrain: None,
            sets: Vec::new(),
            config: None,
            shard: None,
            merge: Vec::new(),
        }
    }

    /// The job these options describe; an error names the option that is wrong.
    pub fn job(self) -> Result<EvalJob, EvalError> {
        if self.controllers.is_empty() {
            return Err(EvalError::setting(
                "controllers",
                "at least one controller is required",
            ));
        }
        let sets = terrain_sets(self.terrain.as_deref(), self.sets)
            .map_err(|e| EvalError::setting("terrain", e))?;
        let disturbance = job::sweep_disturbance(self.disturbance, &self.durations)?;
        let grid = job::grid_for(
            &self.grid,
            self.episodes,
            self.no_extension,
            disturbance,
            self.directions.as_deref(),
        )?;
        Ok(EvalJob {
            controllers: self.controllers,
            name: self.name,
            grid,
            out: self.out,
            instance: self.instance,
            seed: self.seed,
            threads: self.threads,
            nominal: self.nominal,
            config: self
                .config
                .as_deref()
                .map(LocorefConfig::load)
                .transpose()?,
            sets,
            disturbance,
            shard: self.shard,
            merge: self.merge,
            durations: self.durations,
            recovery: self.recovery.then(RecoveryConfig::default),
        })
    }
}

/// `sets` after the `terrain.*` overrides of the short spelling `terrain`, if any (the error
/// names the spelling and the accepted forms).
pub fn terrain_sets(terrain: Option<&str>, sets: Vec<String>) -> Result<Vec<String>, String> {
    let Some(spec) = terrain else {
        return Ok(sets);
    };
    let mut all = locoref_env::terrain::spec_overrides(spec)?;
    all.extend(sets);
    Ok(all)
}

/// A disturbance mode by name: `velocity_jump`, `force_pulse` or `angular_jump` (dashes
/// accepted for underscores, as on the command line).
pub fn parse_disturbance(name: &str) -> Result<DisturbanceMode, String> {
    match name.replace('-', "_").as_str() {
        "velocity_jump" => Ok(DisturbanceMode::VelocityJump),
        "force_pulse" => Ok(DisturbanceMode::ForcePulse),
        "angular_jump" => Ok(DisturbanceMode::AngularJump),
        _ => Err(format!(
            "disturbance must be 'velocity_jump', 'force_pulse' or 'angular_jump', got '{name}'"
        )),
    }
}

/// Runs an evaluation job, handing its progress to `on_event`, and writes its figures to
/// `json` if given.
pub fn run_eval(
    job: &EvalJob,
    json: Option<&Path>,
    on_event: &(dyn Fn(&EvalEvent) + Sync),
) -> Result<EvalOutcome, EvalError> {
    let outcome = job::run_eval(job, on_event)?;
    if let Some(p) = json {
        job::write_json_atomic(p, &outcome.summary_json())?;
    }
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disturbance_names_round_trip_through_serde_names() {
        for mode in [
            DisturbanceMode::VelocityJump,
            DisturbanceMode::ForcePulse,
            DisturbanceMode::AngularJump,
        ] {
            let name = serde_json::to_value(mode).unwrap();
            let name = name.as_str().unwrap();
            assert_eq!(parse_disturbance(name).unwrap(), mode);
            assert_eq!(parse_disturbance(&name.replace('_', "-")).unwrap(), mode);
        }
        let e = parse_disturbance("kick").unwrap_err();
        assert!(e.contains("'kick'") && e.contains("angular_jump"), "{e}");
    }

    #[test]
    fn each_terrain_spelling_is_the_config_of_its_explicit_overrides() {
        let explicit: [(&str, &[&str]); 7] = [
            ("plane", &["terrain.kind=plane"]),
            (
                "rough:0.02",
                &["terrain.kind=rough", "terrain.amplitude=0.02"],
            ),
            (
                "rough:0.04",
                &["terrain.kind=rough", "terrain.amplitude=0.04"],
            ),
            ("slope:10", &["terrain.kind=slope", "terrain.angle_deg=10"]),
            (
                "slope:-20",
                &[
                    "terrain.kind=slope",
                    "terrain.angle_deg=20",
                    "terrain.direction=down",
                ],
            ),
            // the quick suite's staircase (experiments/terrain-quick.sh)
            (
                "steps:0.05",
                &[
                    "terrain.kind=steps",
                    "terrain.step_height=0.05",
                    "terrain.resolution=0.02",
                    "terrain.length=16",
                    "terrain.width=3",
                ],
            ),
            (
                "steps:-0.1",
                &[
                    "terrain.kind=steps",
                    "terrain.step_height=0.1",
                    "terrain.direction=down",
                    "terrain.resolution=0.02",
                    "terrain.length=16",
                    "terrain.width=3",
                ],
            ),
        ];
        let json = |sets: Vec<String>| {
            let c = LocorefConfig::default().with_overrides(&sets).unwrap();
            serde_json::to_string(&c).unwrap()
        };
        let ground = vec!["controller.ground.footholds=true".to_string()];
        for (spec, sets) in explicit {
            let mut want: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            want.extend(ground.clone());
            let got = terrain_sets(Some(spec), ground.clone()).unwrap();
            assert_eq!(json(got), json(want), "{spec}");
        }
        // the plane's spelling is the paper's configuration
        assert_eq!(
            json(terrain_sets(Some("plane"), Vec::new()).unwrap()),
            json(Vec::new())
        );
        // later --set overrides win over the spelling's
        let got = terrain_sets(Some("rough:0.02"), vec!["terrain.amplitude=0.03".into()]);
        assert_eq!(
            json(got.unwrap()),
            json(vec![
                "terrain.kind=rough".into(),
                "terrain.amplitude=0.03".into()
            ])
        );
        let e = terrain_sets(Some("slope"), Vec::new()).unwrap_err();
        assert!(e.contains("`slope`") && e.contains("steps:HEIGHT"), "{e}");
        let mut r = EvalRequest::new(
            vec![ControllerRef::Fixed(
                locoref_eval::env_runner::ControllerKind::Backbone,
            )],
            PathBuf::from("unused"),
        );
        r.terrain = Some("hill:2".into());
        let e = r.job().unwrap_err();
        assert!(
            matches!(&e, EvalError::InvalidArgument { name: "terrain", reason } if reason.contains("`hill:2`")),
            "{e}"
        );
    }

    #[test]
    fn a_duration_sweep_becomes_force_pulses_and_angular_kicks_get_their_grid() {
        let out = PathBuf::from("unused");
        let mut r = EvalRequest::new(
            vec![ControllerRef::Fixed(
                locoref_eval::env_runner::ControllerKind::Backbone,
            )],
            out.clone(),
        );
        r.grid = "quick".into();
        r.durations = vec![0.05, 0.2];
        let job = r.clone().job().unwrap();
        assert_eq!(job.disturbance, DisturbanceMode::ForcePulse);
        assert_eq!(job.durations, vec![0.05, 0.2]);
        r.durations.clear();
        r.disturbance = DisturbanceMode::AngularJump;
        r.recovery = true;
        let job = r.clone().job().unwrap();
        assert_eq!(
            job.grid.magnitudes,
            locoref_eval::GridSpec::angular_quick().magnitudes
        );
        assert!(job.recovery.is_some());
        r.durations = vec![0.1];
        let e = r.clone().job().unwrap_err();
        assert!(
            matches!(&e, EvalError::InvalidArgument { name: "durations", reason } if reason.contains("angular-jump")),
            "{e}"
        );
        r.controllers.clear();
        let e = r.job().unwrap_err();
        assert!(
            matches!(
                e,
                EvalError::InvalidArgument {
                    name: "controllers",
                    ..
                }
            ),
            "{e}"
        );
    }
}
