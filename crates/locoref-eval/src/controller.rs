//! Which controller drives the robot: one reference type with one parser for every layer
//! (`run`, `demo`, `replay`, `eval`, `bench`, plan jobs and the Python package).
//!
//! Spellings: `backbone` (the model-based backbone with neutral references), `mpc` (the
//! MPC+WBIC baseline), `proposed` (the newest finished proposed run of `reproduction/`),
//! `policy:PATH` (a `locoref train` checkpoint supervising its driver) and `train:JOB` (the
//! final policy of a train job of a reproduction plan).

use crate::env_runner::ControllerKind;
use locoref_env::config::Driver;
use locoref_rl::LocorefConfig;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// A reference to a controller, as the command line, a plan and Python spell it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ControllerRef {
    /// A model-based controller without a policy: [`ControllerKind::Backbone`] or
    /// [`ControllerKind::Mpc`].
    Fixed(ControllerKind),
    /// A trained policy checkpoint (safetensors written by `locoref train`).
    Policy(PathBuf),
    /// The newest `reproduction/proposed-s*/final.safetensors`.
    Proposed,
    /// The final policy of a plan's train job (`OUT/<job>/final.safetensors`).
    TrainJob(String),
}

/// The spellings of [`ControllerRef`], to say which a layer accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefForm {
    /// `backbone`.
    Backbone,
    /// `mpc`.
    Mpc,
    /// `proposed`.
    Proposed,
    /// `policy:PATH`.
    Policy,
    /// `train:JOB`.
    TrainJob,
}

impl RefForm {
    /// How the form is written in a message.
    fn spelling(self) -> &'static str {
        match self {
            RefForm::Backbone => "backbone",
            RefForm::Mpc => "mpc",
            RefForm::Proposed => "proposed",
            RefForm::Policy => "policy:PATH",
            RefForm::TrainJob => "train:JOB",
        }
    }

    /// What `run`, `demo` and `replay` accept.
    pub const EPISODE: &'static [RefForm] = &[
        RefForm::Backbone,
        RefForm::Mpc,
        RefForm::Proposed,
        RefForm::Policy,
    ];
    /// What `eval` (and Python's `evaluate`) accepts.
    pub const EVAL: &'static [RefForm] = &[RefForm::Backbone, RefForm::Mpc, RefForm::Policy];
    /// What a plan's eval job accepts.
    pub const PLAN: &'static [RefForm] = &[RefForm::Backbone, RefForm::Mpc, RefForm::TrainJob];
    /// The fixed controllers only (benchmarks of the 500 Hz tick).
    pub const FIXED: &'static [RefForm] = &[RefForm::Backbone, RefForm::Mpc];
}

/// "a, b or c".
fn one_of(forms: &[RefForm]) -> String {
    let names: Vec<&str> = forms.iter().map(|f| f.spelling()).collect();
    match names.split_last() {
        None => String::new(),
        Some((last, [])) => (*last).to_string(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
    }
}

impl ControllerRef {
    /// The spelling this reference has.
    pub fn form(&self) -> RefForm {
        match self {
            ControllerRef::Fixed(ControllerKind::Mpc) => RefForm::Mpc,
            ControllerRef::Fixed(_) => RefForm::Backbone,
            ControllerRef::Policy(_) => RefForm::Policy,
            ControllerRef::Proposed => RefForm::Proposed,
            ControllerRef::TrainJob(_) => RefForm::TrainJob,
        }
    }

    /// Parses `s`, accepting only the spellings in `accepted`; the error lists them.
    pub fn parse_accepting(s: &str, accepted: &[RefForm]) -> Result<Self, String> {
        let bad = || format!("controller must be {}, got '{s}'", one_of(accepted));
        let r = s.parse::<ControllerRef>().map_err(|_| bad())?;
        if accepted.contains(&r.form()) {
            Ok(r)
        } else {
            Err(bad())
        }
    }

    /// The fixed controller, if this is one.
    pub fn fixed(&self) -> Option<ControllerKind> {
        match self {
            ControllerRef::Fixed(k) => Some(*k),
            _ => None,
        }
    }

    /// The policy file for `proposed` ([`proposed_policy`]) and `policy:PATH`; `None` for the
    /// fixed controllers; an error for `train:JOB`, which only a plan can resolve.
    pub fn policy_path(&self) -> Result<Option<PathBuf>, String> {
        match self {
            ControllerRef::Fixed(_) => Ok(None),
            ControllerRef::Policy(p) => Ok(Some(p.clone())),
            ControllerRef::Proposed => proposed_policy().map(Some),
            ControllerRef::TrainJob(j) => Err(format!(
                "train:{j} names a job of a reproduction plan; only a plan's eval job can use it"
            )),
        }
    }
}

impl FromStr for ControllerRef {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "backbone" => Ok(Self::Fixed(ControllerKind::Backbone)),
            "mpc" => Ok(Self::Fixed(ControllerKind::Mpc)),
            "proposed" => Ok(Self::Proposed),
            _ => {
                if let Some(p) = s.strip_prefix("policy:").filter(|p| !p.is_empty()) {
                    Ok(Self::Policy(PathBuf::from(p)))
                } else if let Some(j) = s.strip_prefix("train:").filter(|j| !j.is_empty()) {
                    Ok(Self::TrainJob(j.to_string()))
                } else {
                    Err(format!(
                        "controller must be {}, got '{s}'",
                        one_of(&[
                            RefForm::Backbone,
                            RefForm::Mpc,
                            RefForm::Proposed,
                            RefForm::Policy,
                            RefForm::TrainJob
                        ])
                    ))
                }
            }
        }
    }
}

impl fmt::Display for ControllerRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ControllerRef::Fixed(ControllerKind::Mpc) => f.write_str("mpc"),
            ControllerRef::Fixed(_) => f.write_str("backbone"),
            ControllerRef::Policy(p) => write!(f, "policy:{}", p.display()),
            ControllerRef::Proposed => f.write_str("proposed"),
            ControllerRef::TrainJob(j) => write!(f, "train:{j}"),
        }
    }
}

impl ControllerKind {
    /// Sets the configuration's in-loop driver for a fixed controller (a policy keeps the
    /// driver it was trained with).
    pub fn apply(self, cfg: &mut LocorefConfig) {
        match self {
            ControllerKind::Backbone => cfg.env.driver = Driver::Structured,
            ControllerKind::Mpc => cfg.env.driver = Driver::Mpc,
            ControllerKind::Policy => {}
        }
    }
}

/// The finished proposed run `--controller proposed` uses: the newest
/// `reproduction/proposed-s*/final.safetensors` (written when a seed reaches its horizon).
pub fn proposed_policy() -> Result<PathBuf, String> {
    let root = Path::new("reproduction");
    let mut found: Vec<(std::time::SystemTime, PathBuf)> = std::fs::read_dir(root)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("proposed-s"))
        .map(|e| e.path().join("final.safetensors"))
        .filter_map(|p| Some((std::fs::metadata(&p).ok()?.modified().ok()?, p)))
        .collect();
    found.sort();
    found.pop().map(|(_, p)| p).ok_or_else(|| {
        "no finished proposed run under reproduction/ yet (`locoref reproduce --plan \
         configs/reproduce-paper.toml --out reproduction` writes proposed-s0/final.safetensors \
         at 85 M transitions; `--status` shows how far it is). Meanwhile pass a checkpoint, e.g. \
         --controller policy:reproduction/proposed-s0/progress/10.48576M/policy.safetensors"
            .to_string()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_spelling_round_trips_and_the_error_lists_what_a_layer_accepts() {
        for s in [
            "backbone",
            "mpc",
            "proposed",
            "policy:a/b.safetensors",
            "train:s0",
        ] {
            let r: ControllerRef = s.parse().unwrap();
            assert_eq!(r.to_string(), s);
            assert_eq!(ControllerRef::parse_accepting(s, &[r.form()]).unwrap(), r);
        }
        let e = ControllerRef::parse_accepting("proposed", RefForm::EVAL).unwrap_err();
        assert_eq!(
            e,
            "controller must be backbone, mpc or policy:PATH, got 'proposed'"
        );
        let e = ControllerRef::parse_accepting("policy:", RefForm::EPISODE).unwrap_err();
        assert!(e.contains("backbone, mpc, proposed or policy:PATH"), "{e}");
        let e = ControllerRef::parse_accepting("train:x", RefForm::FIXED).unwrap_err();
        assert!(e.ends_with("must be backbone or mpc, got 'train:x'"), "{e}");
        assert!("nope".parse::<ControllerRef>().is_err());
        assert!(ControllerRef::TrainJob("j".into()).policy_path().is_err());
    }

    #[test]
    fn fixed_controllers_set_the_driver_and_policies_keep_theirs() {
        let mut cfg = LocorefConfig::default();
        ControllerKind::Mpc.apply(&mut cfg);
        assert_eq!(cfg.env.driver, Driver::Mpc);
        cfg.env.driver = Driver::Joint;
        ControllerKind::Policy.apply(&mut cfg);
        assert_eq!(cfg.env.driver, Driver::Joint);
        ControllerKind::Backbone.apply(&mut cfg);
        assert_eq!(cfg.env.driver, Driver::Structured);
    }
}
