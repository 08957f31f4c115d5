//! What a job's folder records (`job.json`: its spec as the plan spells it, the effective
//! configuration without `train.threads` / `train.keep_checkpoints`, and the fingerprints of
//! what it reads) and the comparison of that record with the plan.

use super::schema::{EvalTask, Task};
use super::{create_dir, e2s, set_key, PlanEvent, Runner, JOB_FORMAT};
use locoref_env::config::DisturbanceMode;
use locoref_eval::controller::ControllerRef;
use locoref_io::fnv1a64;
use locoref_rl::run::latest_checkpoint;
use locoref_rl::LocorefConfig;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;

/// Why a job cannot run: its recorded inputs differ from the plan's.
pub(super) struct Mismatch(pub(super) String);

/// The configuration without the keys that do not change results.
pub(super) fn canonical(cfg: &LocorefConfig) -> LocorefConfig {
    let mut c = cfg.clone();
    c.train.threads = 0;
    c.train.keep_checkpoints = 0;
    c
}

fn file_fingerprint(path: &Path) -> Result<String, String> {
    let bytes = locoref_io::read_limited(path, "job input", locoref_io::MAX_CHECKPOINT_BYTES)
        .map_err(|e| e.to_string())?;
    Ok(format!("{:016x}", fnv1a64(&bytes)))
}

/// Flattens JSON objects into `a.b.c` paths with printed leaf values.
fn flatten(prefix: &str, v: &Value, out: &mut BTreeMap<String, String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&p, x, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// Human-readable differences `path: old -> new` between two JSON values (at most 8).
fn json_diff(prefix: &str, old: &Value, new: &Value) -> Vec<String> {
    let (mut a, mut b) = (BTreeMap::new(), BTreeMap::new());
    flatten(prefix, old, &mut a);
    flatten(prefix, new, &mut b);
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    let unset = "(unset)".to_string();
    let diffs: Vec<String> = keys
        .into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| {
            format!(
                "{k}: {} -> {}",
                a.get(k).unwrap_or(&unset),
                b.get(k).unwrap_or(&unset)
            )
        })
        .collect();
    let n = diffs.len();
    let mut out: Vec<String> = diffs.into_iter().take(8).collect();
    if n > 8 {
        out.push(format!("and {} more", n - 8));
    }
    out
}

impl Runner<'_> {
    /// The effective training configuration of a train job.
    pub(super) fn train_config(&self, i: usize) -> Result<LocorefConfig, String> {
        let j = &self.plan.jobs[i];
        let Task::Train(t) = &j.task else {
            return Err(format!("job `{}` is not a train job", j.name));
        };
        let base = match &t.config {
            Some(p) => LocorefConfig::load(p)?,
            None => LocorefConfig::default(),
        };
        let mut cfg = base
            .with_overrides(&t.sets)
            .map_err(|e| format!("job `{}`: {e}", j.name))?;
        // a plan keeps the newest checkpoint only, unless the job says otherwise
        if !t
            .sets
            .iter()
            .any(|s| set_key(s) == "train.keep_checkpoints")
        {
            cfg.train.keep_checkpoints = 1;
        }
        if let Some(n) = self.threads {
            cfg.train.threads = n;
        }
        if let Some(g) = t.ablation {
            if !cfg.env.ablations.contains(&g) {
                cfg.env.ablations.push(g);
            }
        }
        if let Some(from) = &t.init_from {
            cfg.train.init_from = Some(self.out.join(from).join("final.safetensors"));
        }
        Ok(cfg)
    }

    /// The configuration an eval job passes: `config`, `sets` and the disturbance mode.
    #[allow(clippy::type_complexity)]
    pub(super) fn eval_config(
        &self,
        name: &str,
        e: &EvalTask,
    ) -> Result<(Option<LocorefConfig>, Vec<String>, DisturbanceMode), String> {
        let cfg = match &e.config {
            Some(p) => Some(LocorefConfig::load(p)?),
            None => None,
        };
        // validate now so a bad key fails before any job runs
        Self::effective_eval_config(&cfg, &e.sets, e.disturbance)
            .map_err(|err| format!("job `{name}`: {err}"))?;
        Ok((cfg, e.sets.clone(), e.disturbance))
    }

    /// The configuration an eval job's fixed controllers run with.
    pub(super) fn effective_eval_config(
        cfg: &Option<LocorefConfig>,
        sets: &[String],
        mode: DisturbanceMode,
    ) -> Result<LocorefConfig, String> {
        let mut c = cfg.clone().unwrap_or_default().with_overrides(sets)?;
        c.env.disturbance.mode = mode;
        Ok(c)
    }

    /// The job's input record (`job.json` content); `None` while its inputs do not exist yet.
    pub(super) fn record(&self, i: usize) -> Result<Option<Value>, String> {
        let j = &self.plan.jobs[i];
        let mut spec = j.raw.clone();
        spec.after.clear(); // ordering only, not an input
        spec.sets
            .retain(|s| !matches!(set_key(s), "train.threads" | "train.keep_checkpoints"));
        let (config, inputs) = match &j.task {
            Task::Train(t) => {
                let mut cfg = canonical(&self.train_config(i)?);
                let mut inputs = serde_json::Map::new();
                if let Some(from) = &t.init_from {
                    // the policy it starts from by content, not by the plan's output folder
                    let p = self.out.join(from).join("final.safetensors");
                    if !p.exists() {
                        return Ok(None);
                    }
                    inputs.insert(from.clone(), file_fingerprint(&p)?.into());
                    cfg.train.init_from = Some(format!("train:{from}").into());
                }
                (
                    serde_json::to_value(cfg).map_err(e2s)?,
                    Value::Object(inputs),
                )
            }
            Task::Eval(e) => {
                let (cfg, sets, mode) = self.eval_config(&j.name, e)?;
                let cfg = Self::effective_eval_config(&cfg, &sets, mode)?;
                let mut inputs = serde_json::Map::new();
                for c in &e.controllers {
                    if let ControllerRef::TrainJob(t) = c {
                        let p = self.out.join(t).join("final.safetensors");
                        if !p.exists() {
                            return Ok(None);
                        }
                        inputs.insert(t.clone(), file_fingerprint(&p)?.into());
                    }
                }
                (
                    serde_json::to_value(canonical(&cfg)).map_err(e2s)?,
                    Value::Object(inputs),
                )
            }
            Task::Report(rt) => {
                let mut inputs = serde_json::Map::new();
                for r in &rt.results {
                    // a result set's results.json, or a duration sweep's sweep.json
                    let dir = self.out.join(r);
                    let Some(p) = [
                        locoref_eval::report::RESULTS_FILE,
                        locoref_eval::job::SWEEP_FILE,
                    ]
                    .iter()
                    .map(|f| dir.join(f))
                    .find(|p| p.exists()) else {
                        return Ok(None);
                    };
                    inputs.insert(r.clone(), file_fingerprint(&p)?.into());
                }
                (Value::Null, Value::Object(inputs))
            }
        };
        let spec = serde_json::to_value(&spec).map_err(e2s)?;
        let body = json!({"spec": spec, "config": config, "inputs": inputs});
        let fp = format!(
            "{:016x}",
            fnv1a64(serde_json::to_string(&body).map_err(e2s)?.as_bytes())
        );
        Ok(Some(json!({
            "format": JOB_FORMAT,
            "job": j.name,
            "kind": j.kind().name(),
            "spec": body["spec"],
            "config": body["config"],
            "inputs": body["inputs"],
            "fingerprint": fp,
        })))
    }

    /// Compares the job folder with the plan: `Ok(Err(..))` when they disagree.
    pub(super) fn check(&self, i: usize) -> Result<Result<(), Mismatch>, String> {
        let j = &self.plan.jobs[i];
        let dir = self.dir(i);
        let Some(rec) = self.record(i)? else {
            return Ok(Ok(()));
        };
        let job_json = dir.join("job.json");
        if job_json.exists() {
            let old: Value = serde_json::from_str(
                &locoref_io::read_text_limited(
                    &job_json,
                    "job record",
                    locoref_io::MAX_JSON_FILE_BYTES,
                )
                .map_err(|e| e.to_string())?,
            )
            .map_err(|e| format!("{}: {e}", job_json.display()))?;
            if old["fingerprint"] == rec["fingerprint"] {
                return Ok(Ok(()));
            }
            // The recorded configuration as this build reads it: keys added to the schema
            // after the job started take their defaults, exactly as `train --resume` of the
            // run's own config.toml would. Only a difference in a key both know is a change.
            let old_config = if old["config"].is_object() {
                serde_json::from_value::<LocorefConfig>(old["config"].clone())
                    .ok()
                    .and_then(|c| serde_json::to_value(canonical(&c)).ok())
                    .unwrap_or_else(|| old["config"].clone())
            } else {
                old["config"].clone()
            };
            let mut diffs = Vec::new();
            diffs.extend(json_diff("spec", &old["spec"], &rec["spec"]));
            diffs.extend(json_diff("config", &old_config, &rec["config"]));
            diffs.extend(json_diff("inputs", &old["inputs"], &rec["inputs"]));
            if diffs.is_empty() {
                // same inputs under the newer schema: record them in its form
                (self.on_event)(&PlanEvent::InputsCarriedOver { job: &j.name });
                crate::write_json_atomic(&job_json, &rec)?;
                return Ok(Ok(()));
            }
            return Ok(Err(Mismatch(format!(
                "job `{}`: its inputs changed since {} was started ({}); refusing to mix results: \
                 restore the plan, or move that folder away to redo the job",
                j.name,
                dir.display(),
                diffs.join("; ")
            ))));
        }
        if let Task::Train(t) = &j.task {
            let cfg_path = dir.join("config.toml");
            if cfg_path.exists() {
                let found = canonical(&LocorefConfig::load(&cfg_path)?);
                let found = serde_json::to_value(found).map_err(e2s)?;
                let diffs = json_diff("config", &found, &rec["config"]);
                if !diffs.is_empty() {
                    return Ok(Err(Mismatch(format!(
                        "job `{}`: {} holds a training run with another configuration ({}); \
                         refusing to adopt it: fix the plan or move the folder away",
                        j.name,
                        dir.display(),
                        diffs.join("; ")
                    ))));
                }
                if let Some((_, ck)) = latest_checkpoint(&dir) {
                    let side = ck.with_extension("json");
                    let seed = std::fs::read_to_string(&side)
                        .ok()
                        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
                        .and_then(|v| v["seed"].as_u64());
                    let want = t.seed;
                    if let Some(s) = seed.filter(|&s| s != want) {
                        return Ok(Err(Mismatch(format!(
                            "job `{}`: {} holds a training run with seed {s}, the plan says seed {want}; \
                             refusing to adopt it",
                            j.name,
                            dir.display()
                        ))));
                    }
                }
            }
        }
        Ok(Ok(()))
    }

    /// Writes `job.json` if absent (after [`Runner::check`] accepted the folder).
    pub(super) fn record_inputs(&self, i: usize) -> Result<(), String> {
        let dir = self.dir(i);
        let p = dir.join("job.json");
        if p.exists() {
            return Ok(());
        }
        let rec = self.record(i)?.ok_or_else(|| {
            format!(
                "job `{}`: its inputs are not there yet",
                self.plan.jobs[i].name
            )
        })?;
        if dir.join("config.toml").exists() || dir.join("cache").exists() {
            (self.on_event)(&PlanEvent::Adopting {
                dir: &dir,
                job: &self.plan.jobs[i].name,
            });
        }
        create_dir(&dir)?;
        Ok(crate::write_json_atomic(&p, &rec)?)
    }
}
