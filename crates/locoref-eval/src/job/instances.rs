//! The controller instances of a job: each controller reference resolved to its runner,
//! configuration and cache fingerprint.

use super::*;
use crate::controller::{controller_config, load_policy, LoadedPolicy};

/// A controller instance ready to evaluate.
pub struct BuiltRunner {
    /// The runner.
    pub runner: EnvRunner,
    /// Result-set name of its kind (backbone, mpc_wbic, policy).
    pub name: String,
    /// Instance name.
    pub instance: String,
    /// Cache fingerprint of controller and configuration.
    pub fingerprint: String,
    /// The configuration given to the runner (before its evaluation variant).
    pub cfg: LocorefConfig,
    /// The controller as `--controller` spells it.
    pub controller: String,
}

/// Builds the runner of one controller: `cfg` or, for a policy without it, the training
/// configuration stored in the checkpoint, with the `sets` overrides and the disturbance
/// `mode` (`None`: the configuration's). `controller` must be a fixed controller,
/// `policy:PATH` or `proposed[:s<seed>]` (a shipped policy, whose set is named `proposed`).
pub fn build_runner(
    controller: &ControllerRef,
    cfg: Option<&LocorefConfig>,
    sets: &[String],
    mode: Option<DisturbanceMode>,
    instance: Option<&str>,
    model: &Go2Model,
) -> Result<BuiltRunner, EvalError> {
    if let Some(kind) = controller.fixed() {
        let cfg = controller_config(cfg, None, sets, mode)?;
        let name = kind.name().to_string();
        let fingerprint = format!(
            "{name} config {:016x}",
            locoref_io::fnv1a64(toml::to_string(&cfg).map_err(e2s)?.as_bytes())
        );
        return Ok(BuiltRunner {
            runner: EnvRunner::new(model, &cfg, kind),
            instance: instance.map_or_else(|| name.clone(), str::to_string),
            name,
            fingerprint,
            cfg,
            controller: controller.to_string(),
        });
    }
    let path = controller
        .policy_path()?
        .expect("a non-fixed controller has a policy file");
    let LoadedPolicy {
        bytes,
        metadata,
        policy,
        cfg,
    } = load_policy(&path, cfg, sets, mode)?;
    let seed = metadata.get("seed").and_then(|v| v.as_u64());
    let instance = instance.map_or_else(
        || match seed {
            Some(s) => format!("seed{s}"),
            None => "policy".into(),
        },
        str::to_string,
    );
    let fingerprint = format!(
        "policy {:016x} config {:016x}",
        locoref_io::fnv1a64(&bytes),
        locoref_io::fnv1a64(toml::to_string(&cfg).map_err(e2s)?.as_bytes())
    );
    let abs = std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
    Ok(BuiltRunner {
        runner: EnvRunner::with_policy(model, &cfg, policy),
        name: match controller {
            ControllerRef::Proposed(crate::controller::ShippedPolicy::Robot) => {
                "proposed_robot".to_string()
            }
            ControllerRef::Proposed(_) => "proposed".to_string(),
            _ => ControllerKind::Policy.name().to_string(),
        },
        instance,
        fingerprint,
        cfg,
        controller: format!("policy:{}", abs.display()),
    })
}

/// The controller instances of `job`, checked: several controllers must all be policies
/// with distinct instance names.
pub(super) fn build_instances(
    job: &EvalJob,
    model: &Go2Model,
) -> Result<Vec<BuiltRunner>, EvalError> {
    if job.controllers.is_empty() {
        return Err(EvalError::setting(
            "controllers",
            "at least one controller is required",
        ));
    }
    if job.controllers.len() > 1 {
        if job.controllers.iter().any(|c| c.fixed().is_some()) {
            return Err(EvalError::setting(
                "controllers",
                "several controllers are the instances of one set: all must be policies \
                 (policy:PATH, proposed:s<seed> or proposed:robot)",
            ));
        }
        if job.instance.is_some() {
            return Err(EvalError::setting(
                "instance",
                "names a single controller; with several policies the instances are named by \
                 their training seeds",
            ));
        }
    }
    let mut built = Vec::new();
    for c in &job.controllers {
        let mut b = build_runner(
            c,
            job.config.as_ref(),
            &job.sets,
            Some(job.disturbance),
            job.instance.as_deref(),
            model,
        )?;
        if let Some(rc) = job.recovery {
            // cells with recovery records are another product than survival alone
            b.fingerprint = format!(
                "{} recovery {:016x}",
                b.fingerprint,
                locoref_io::fnv1a64(toml::to_string(&rc).map_err(e2s)?.as_bytes())
            );
            b.runner = b.runner.with_recovery(Some(rc));
        }
        built.push(b);
    }
    let mut names: Vec<&str> = built.iter().map(|b| b.instance.as_str()).collect();
    names.sort_unstable();
    if names.windows(2).any(|w| w[0] == w[1]) {
        return Err(EvalError::from(format!(
            "instance names must differ (policies with the same training seed?): {names:?}"
        )));
    }
    Ok(built)
}
