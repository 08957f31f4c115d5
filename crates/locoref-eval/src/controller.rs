//! Which controller drives the robot: one reference type with one parser for every layer
//! (`run`, `demo`, `replay`, `eval`, `bench`, plan jobs and the Python package).
//!
//! Spellings: `backbone` (the model-based backbone with neutral references), `mpc` (the
//! MPC+WBIC baseline), `proposed` (the released proposed policy, seed 0, which the binary and
//! the Python package carry with seeds 1 and 2: `proposed:s0`, `proposed:s1`, `proposed:s2`),
//! `proposed:robot` (the released policy for running from sensors: seed 0 fine-tuned with the
//! state estimator in a robot's world), `proposed:local` (the newest finished proposed run of
//! `./reproduction/`), `policy:PATH` (a `locoref train` checkpoint supervising its driver) and
//! `train:JOB` (the final policy of a train job of a reproduction plan).

use crate::env_runner::ControllerKind;
use crate::EvalError;
use locoref_env::config::{DisturbanceMode, Driver};
use locoref_rl::{Checkpoint, LocorefConfig, Policy};
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// How a shipped proposed seed is spelt: `proposed:s<seed>`.
pub const SHIPPED_SEED_PREFIX: &str = "proposed:s";

/// How the shipped robot policy is spelt.
pub const SHIPPED_ROBOT: &str = "proposed:robot";

/// A policy the binary and the Python package carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShippedPolicy {
    /// Proposed seed `n` of the paper's plan (noisy true state, the paper's world): spelt
    /// `proposed:s<n>`, `proposed` for seed 0.
    Seed(u8),
    /// The policy for running from sensors (`proposed:robot`): seed 0 fine-tuned with the
    /// state estimator in the loop, a robot's body, sensors and ground randomized under the
    /// paper's pushes, a share of its episodes on the paper's noisy truth
    /// (`configs/robot-mix.toml`, the plan's `robot-train-mix`).
    Robot,
}

impl ShippedPolicy {
    /// The checkpoint's bytes, compiled in.
    pub fn bytes(self) -> &'static [u8] {
        match self {
            ShippedPolicy::Seed(s) => SHIPPED_PROPOSED_POLICIES[usize::from(s)],
            ShippedPolicy::Robot => SHIPPED_ROBOT_POLICY,
        }
    }

    /// The name its unpacked file starts with (`proposed-s0`, `proposed-robot`).
    fn file_stem(self) -> String {
        match self {
            ShippedPolicy::Seed(s) => format!("proposed-s{s}"),
            ShippedPolicy::Robot => "proposed-robot".into(),
        }
    }
}

/// A reference to a controller, as the command line, a plan and Python spell it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ControllerRef {
    /// A model-based controller without a policy: [`ControllerKind::Backbone`] or
    /// [`ControllerKind::Mpc`].
    Fixed(ControllerKind),
    /// A trained policy checkpoint (safetensors written by `locoref train`).
    Policy(PathBuf),
    /// A released policy carried by the software ([`shipped_policy`]): a proposed seed
    /// (`proposed` is seed 0) or the robot policy.
    Proposed(ShippedPolicy),
    /// The newest `./reproduction/proposed-s*/final.safetensors` ([`local_proposed_policy`]).
    ProposedLocal,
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
    /// `proposed` (and `proposed:sN`, `proposed:robot`).
    Proposed,
    /// `proposed:local`.
    ProposedLocal,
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
            RefForm::ProposedLocal => "proposed:local",
            RefForm::Policy => "policy:PATH",
            RefForm::TrainJob => "train:JOB",
        }
    }

    /// What `run`, `demo` and `replay` accept.
    pub const EPISODE: &'static [RefForm] = &[
        RefForm::Backbone,
        RefForm::Mpc,
        RefForm::Proposed,
        RefForm::ProposedLocal,
        RefForm::Policy,
    ];
    /// What `eval` (and Python's `evaluate`) accepts.
    pub const EVAL: &'static [RefForm] = &[
        RefForm::Backbone,
        RefForm::Mpc,
        RefForm::Proposed,
        RefForm::Policy,
    ];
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
            ControllerRef::Proposed(_) => RefForm::Proposed,
            ControllerRef::ProposedLocal => RefForm::ProposedLocal,
            ControllerRef::TrainJob(_) => RefForm::TrainJob,
        }
    }

    /// Parses `s`, accepting only the spellings in `accepted`; the error lists them (or, for a
    /// `proposed:s<seed>` not carried, the seeds that are).
    pub fn parse_accepting(s: &str, accepted: &[RefForm]) -> Result<Self, String> {
        let bad = || format!("controller must be {}, got '{s}'", one_of(accepted));
        let r = s.parse::<ControllerRef>().map_err(|e| {
            // a seed the software does not carry: say which it does
            if accepted.contains(&RefForm::Proposed) && s.starts_with(SHIPPED_SEED_PREFIX) {
                e
            } else {
                bad()
            }
        })?;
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

    /// The policy file for `proposed` ([`proposed_policy`]), `proposed:local`
    /// ([`local_proposed_policy`]) and `policy:PATH`; `None` for the fixed controllers; an error
    /// for `train:JOB`, which only a plan can resolve.
    pub fn policy_path(&self) -> Result<Option<PathBuf>, String> {
        match self {
            ControllerRef::Fixed(_) => Ok(None),
            ControllerRef::Policy(p) => Ok(Some(p.clone())),
            ControllerRef::Proposed(p) => shipped_policy(*p).map(Some),
            ControllerRef::ProposedLocal => local_proposed_policy().map(Some),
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
            "proposed" => Ok(Self::Proposed(ShippedPolicy::Seed(0))),
            SHIPPED_ROBOT => Ok(Self::Proposed(ShippedPolicy::Robot)),
            "proposed:local" => Ok(Self::ProposedLocal),
            _ => {
                if let Some(seed) = s.strip_prefix(SHIPPED_SEED_PREFIX) {
                    shipped_seed(seed).map(|s| Self::Proposed(ShippedPolicy::Seed(s)))
                } else if let Some(p) = s.strip_prefix("policy:").filter(|p| !p.is_empty()) {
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
                            RefForm::ProposedLocal,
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
            ControllerRef::Proposed(ShippedPolicy::Seed(0)) => f.write_str("proposed"),
            ControllerRef::Proposed(ShippedPolicy::Seed(seed)) => write!(f, "proposed:s{seed}"),
            ControllerRef::Proposed(ShippedPolicy::Robot) => f.write_str(SHIPPED_ROBOT),
            ControllerRef::ProposedLocal => f.write_str("proposed:local"),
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

/// The released proposed policies, by training seed (seeds 0, 1 and 2 of
/// `configs/reproduce-paper.toml`, 85 M transitions each; byte-identical to
/// `reproduction/proposed-s<seed>/final.safetensors`), compiled into the binary and the Python
/// extension. `proposed` is seed 0.
pub const SHIPPED_PROPOSED_POLICIES: [&[u8]; 3] = [
    include_bytes!("../../../assets/policies/proposed-s0.safetensors"),
    include_bytes!("../../../assets/policies/proposed-s1.safetensors"),
    include_bytes!("../../../assets/policies/proposed-s2.safetensors"),
];

/// The released robot policy (`proposed:robot`; byte-identical to
/// `reproduction/robot-train-mix/final.safetensors`), compiled into the binary and the Python
/// extension: what the deploy stack and `locoref go2` run by default.
pub const SHIPPED_ROBOT_POLICY: &[u8] =
    include_bytes!("../../../assets/policies/proposed-robot.safetensors");

/// The seed of `proposed:s<seed>`, if the software carries that seed; else an error naming
/// the seeds it carries.
fn shipped_seed(seed: &str) -> Result<u8, String> {
    seed.parse::<u8>()
        .ok()
        .filter(|&s| usize::from(s) < SHIPPED_PROPOSED_POLICIES.len())
        .ok_or_else(|| {
            let last = SHIPPED_PROPOSED_POLICIES.len() - 1;
            format!(
                "proposed:s{seed}: the software carries the proposed policies of seeds 0 to \
                 {last} (proposed:s0 ... proposed:s{last}) and {SHIPPED_ROBOT}; another run goes \
                 through policy:PATH"
            )
        })
}

/// The folder the shipped policy is unpacked into: `$LOCOREF_CACHE_DIR`, else
/// `$XDG_CACHE_HOME/locoref`, else `~/.cache/locoref`, else the temporary folder's `locoref`.
pub fn cache_dir() -> PathBuf {
    let env = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    env("LOCOREF_CACHE_DIR")
        .or_else(|| env("XDG_CACHE_HOME").map(|p| p.join("locoref")))
        .or_else(|| env("HOME").map(|p| p.join(".cache").join("locoref")))
        .unwrap_or_else(|| std::env::temp_dir().join("locoref"))
}

/// The file `--controller proposed:s<seed>` or `proposed:robot` uses (`proposed` is seed 0):
/// the shipped policy, unpacked (once, atomically) to `cache_dir()/policies/<stem>-<content
/// hash>.safetensors`, from any working directory. The error names the path it could not write,
/// or the seeds carried.
pub fn shipped_policy(p: ShippedPolicy) -> Result<PathBuf, String> {
    unpack_shipped_policy(&cache_dir().join("policies"), p)
}

/// Writes the shipped policy `p` into `dir` unless an identical copy is there; its path.
fn unpack_shipped_policy(dir: &Path, p: ShippedPolicy) -> Result<PathBuf, String> {
    if let ShippedPolicy::Seed(seed) = p {
        shipped_seed(&seed.to_string())?;
    }
    let bytes = p.bytes();
    let path = dir.join(format!(
        "{}-{:016x}.safetensors",
        p.file_stem(),
        locoref_io::fnv1a64(bytes)
    ));
    if std::fs::read(&path).is_ok_and(|b| b == bytes) {
        return Ok(path);
    }
    let fail = |e: std::io::Error| {
        format!(
            "cannot unpack the shipped proposed policy to {} ({e}); set LOCOREF_CACHE_DIR to a \
             writable folder",
            path.display()
        )
    };
    std::fs::create_dir_all(dir).map_err(fail)?;
    locoref_io::atomic_write(&path, bytes).map_err(|e| fail(e.source))?;
    Ok(path)
}

/// The file `--controller proposed:local` uses: the newest
/// `./reproduction/proposed-s*/final.safetensors` (written when a seed of the plan reaches its
/// horizon). The error names the folder it looked in.
pub fn local_proposed_policy() -> Result<PathBuf, String> {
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
        let looked = std::path::absolute(root).unwrap_or_else(|_| root.to_path_buf());
        format!(
            "proposed:local: no finished proposed run in {} (no proposed-s*/final.safetensors; \
             `locoref reproduce --plan configs/reproduce-paper.toml --out reproduction` writes \
             them at 85 M transitions, `--status` shows how far it is). `--controller proposed` \
             runs the released policy; a checkpoint runs with --controller policy:PATH",
            looked.display()
        )
    })
}

/// The configuration a controller runs with: `cfg` (or `stored`, a policy's training
/// configuration, or the defaults), then the `sets` overrides, then the disturbance mode if
/// given.
pub fn controller_config(
    cfg: Option<&LocorefConfig>,
    stored: Option<LocorefConfig>,
    sets: &[String],
    mode: Option<DisturbanceMode>,
) -> Result<LocorefConfig, EvalError> {
    let mut c = match cfg {
        Some(c) => c.clone(),
        None => stored.unwrap_or_default(),
    }
    .with_overrides(sets)?;
    if let Some(m) = mode {
        c.env.disturbance.mode = m;
    }
    Ok(c)
}

/// A policy checkpoint loaded the one way evaluation, `run`, `replay` and the deploy stack
/// load it.
pub struct LoadedPolicy {
    /// The file's bytes (their hash is the policy's part of a cache fingerprint).
    pub bytes: Vec<u8>,
    /// The checkpoint's `locoref` metadata (seed, transitions, stored configuration).
    pub metadata: serde_json::Value,
    /// The actor with its frozen observation normalizer.
    pub policy: Policy,
    /// The configuration it runs with ([`controller_config`]; the stored training
    /// configuration, ablation masks included, unless `cfg` is given).
    pub cfg: LocorefConfig,
}

/// Loads the policy at `path` (bounded read), its configuration, and checks that its widths
/// are those of the configuration's driver.
pub fn load_policy(
    path: &Path,
    cfg: Option<&LocorefConfig>,
    sets: &[String],
    mode: Option<DisturbanceMode>,
) -> Result<LoadedPolicy, EvalError> {
    let named = |e: &dyn fmt::Display| EvalError::Other(format!("{}: {e}", path.display()));
    // the read's refusal names the file itself
    let bytes = locoref_rl::checkpoint::read_checkpoint_bytes(path)
        .map_err(|e| EvalError::Other(e.to_string()))?;
    let ck = Checkpoint::from_bytes(&bytes).map_err(|e| named(&e))?;
    let policy = Policy::from_checkpoint(&ck, 1).map_err(|e| named(&e))?;
    let stored = match (cfg, ck.metadata.get("config")) {
        (None, Some(v)) => Some(
            serde_json::from_value::<LocorefConfig>(v.clone())
                .map_err(|e| named(&format!("the stored training config does not load: {e}")))?,
        ),
        _ => None,
    };
    let cfg = controller_config(cfg, stored, sets, mode)?;
    let driver = locoref_env::env::policy_driver(cfg.env.driver);
    ck.expect_dims(
        locoref_env::env::obs_dim(driver),
        locoref_env::env::action_dim(driver),
    )
    .map_err(|e| EvalError::Other(format!("{} (env.driver {driver:?}): {e}", path.display())))?;
    Ok(LoadedPolicy {
        bytes,
        metadata: ck.metadata,
        policy,
        cfg,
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
            "proposed:s1",
            "proposed:s2",
            "proposed:robot",
            "proposed:local",
            "policy:a/b.safetensors",
            "train:s0",
        ] {
            let r: ControllerRef = s.parse().unwrap();
            assert_eq!(r.to_string(), s);
            assert_eq!(ControllerRef::parse_accepting(s, &[r.form()]).unwrap(), r);
        }
        let e = ControllerRef::parse_accepting("proposed:local", RefForm::EVAL).unwrap_err();
        assert_eq!(
            e,
            "controller must be backbone, mpc, proposed or policy:PATH, got 'proposed:local'"
        );
        let e = ControllerRef::parse_accepting("policy:", RefForm::EPISODE).unwrap_err();
        assert!(
            e.contains("backbone, mpc, proposed, proposed:local or policy:PATH"),
            "{e}"
        );
        let e = ControllerRef::parse_accepting("train:x", RefForm::FIXED).unwrap_err();
        assert!(e.ends_with("must be backbone or mpc, got 'train:x'"), "{e}");
        assert!("nope".parse::<ControllerRef>().is_err());
        assert!(ControllerRef::TrainJob("j".into()).policy_path().is_err());
    }

    #[test]
    fn the_shipped_policies_are_the_reproductions_seeds_and_unpack_once() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let dir = std::env::temp_dir().join(format!("locoref-shipped-{}", std::process::id()));
        for (seed, bytes) in SHIPPED_PROPOSED_POLICIES.iter().enumerate() {
            let committed = std::fs::read(
                root.join(format!("reproduction/proposed-s{seed}/final.safetensors")),
            )
            .expect("the committed proposed policy");
            assert!(*bytes == committed.as_slice(), "seed {seed}");
            let ck = locoref_rl::Checkpoint::from_bytes(bytes).unwrap();
            assert_eq!(ck.metadata["transitions"].as_u64(), Some(85_065_728));
            assert_eq!(
                ck.metadata["seed"].as_u64(),
                Some(seed as u64),
                "seed {seed}"
            );
            let p = ShippedPolicy::Seed(seed as u8);
            let a = unpack_shipped_policy(&dir, p).unwrap();
            let modified = std::fs::metadata(&a).unwrap().modified().unwrap();
            let b = unpack_shipped_policy(&dir, p).unwrap();
            assert_eq!(a, b);
            assert_eq!(std::fs::metadata(&b).unwrap().modified().unwrap(), modified);
            assert_eq!(std::fs::read(&b).unwrap(), committed);
            let r: ControllerRef = format!("proposed:s{seed}").parse().unwrap();
            assert_eq!(r, ControllerRef::Proposed(p));
        }
        // the robot policy: the plan's robot-train-mix, continuing the 10.5 M estimator arm
        // of seed 0, run from the estimator with the foot sensors and the airborne rule
        let committed = std::fs::read(root.join("reproduction/robot-train-mix/final.safetensors"))
            .expect("the committed robot policy");
        assert!(SHIPPED_ROBOT_POLICY == committed.as_slice());
        let ck = locoref_rl::Checkpoint::from_bytes(SHIPPED_ROBOT_POLICY).unwrap();
        assert_eq!(ck.metadata["transitions"].as_u64(), Some(28_835_840));
        let stored: LocorefConfig = serde_json::from_value(ck.metadata["config"].clone()).unwrap();
        assert_eq!(
            stored.env.state,
            locoref_env::config::StateSource::Estimated
        );
        assert!(stored.env.sensors.foot_force);
        assert!(stored.env.estimator.airborne_schedule_trust);
        assert_eq!(stored.env.truth_share, 0.3);
        assert_eq!(
            stored.train.init_from.as_deref(),
            Some(Path::new(
                "reproduction/proposed-s0-estimated-ft/final.safetensors"
            ))
        );
        let a = unpack_shipped_policy(&dir, ShippedPolicy::Robot).unwrap();
        assert!(a
            .file_name()
            .unwrap()
            .to_str()
            .unwrap()
            .starts_with("proposed-robot-"));
        assert_eq!(std::fs::read(&a).unwrap(), committed);
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            SHIPPED_PROPOSED_POLICIES.len() + 1,
            "one file per shipped policy, no temporary left"
        );
        std::fs::remove_dir_all(&dir).ok();
        // `proposed` is seed 0 and prints as such; a seed not carried is refused naming those that are
        let s0 = ControllerRef::Proposed(ShippedPolicy::Seed(0));
        assert_eq!("proposed".parse(), Ok(s0.clone()));
        assert_eq!(s0.to_string(), "proposed");
        for bad in ["proposed:s3", "proposed:s", "proposed:sx"] {
            let e = ControllerRef::parse_accepting(bad, RefForm::EPISODE).unwrap_err();
            assert!(
                e.contains("seeds 0 to 2 (proposed:s0 ... proposed:s2) and proposed:robot"),
                "{e}"
            );
        }
        assert!(unpack_shipped_policy(&dir, ShippedPolicy::Seed(3)).is_err());
        let e = ControllerRef::parse_accepting("proposed:s1", RefForm::PLAN).unwrap_err();
        assert!(
            e.starts_with("controller must be backbone, mpc or train:JOB"),
            "{e}"
        );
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
