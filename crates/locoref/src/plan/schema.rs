//! The plan file: `[[job]]` tables as the file spells them ([`RawJob`]), checked and turned
//! into typed jobs ([`JobSpec`] with a [`Task`] per kind) with their dependencies.

use locoref_env::config::{ActionGroup, DisturbanceMode};
use locoref_eval::controller::{ControllerRef, RefForm};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Default transitions between progress evaluations of a train job.
pub const DEFAULT_PROGRESS_EVERY: u64 = 10_000_000;
/// Default episodes per cell of a progress evaluation (quick grid).
pub const DEFAULT_PROGRESS_EPISODES: u32 = 20;

/// What a job does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobKind {
    /// PPO training (`locoref train`).
    Train,
    /// A disturbance-survival grid (`locoref eval`).
    Eval,
    /// A side-by-side comparison of eval results (`locoref report`).
    Report,
}

impl JobKind {
    /// The kind's plan spelling.
    pub fn name(self) -> &'static str {
        match self {
            JobKind::Train => "train",
            JobKind::Eval => "eval",
            JobKind::Report => "report",
        }
    }

    /// The kind's name with its indefinite article, for messages ("an eval job").
    pub fn with_article(self) -> &'static str {
        match self {
            JobKind::Train => "a train",
            JobKind::Eval => "an eval",
            JobKind::Report => "a report",
        }
    }
}

/// One `[[job]]` table as the plan file spells it (recorded as such in `job.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawJob {
    /// Unique name ([a-z0-9_-]); also the job's folder.
    pub name: String,
    /// train, eval or report.
    pub kind: JobKind,
    /// Jobs that must finish first (eval and report jobs also depend on what they read).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub after: Vec<String>,
    /// train/eval: configuration file, relative to the working directory (default: built-in).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<PathBuf>,
    /// train: seed of the run; eval: base seed of the episode seeds (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// train/eval: `key=value` configuration overrides.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sets: Vec<String>,
    /// train: an action group held neutral (foothold, body_velocity, force, height, cadence).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ablation: Option<String>,
    /// train: start from the final policy of this train job (`train:JOB`; its
    /// `OUT/<JOB>/final.safetensors` as `train.init_from`), which it then depends on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<String>,
    /// train: transitions between progress evaluations (default 10 M; 0 turns them off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub progress_every: Option<u64>,
    /// train: episodes per cell of the progress evaluations' quick grid (default 20).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub progress_episodes: Option<u32>,
    /// eval: backbone, mpc or train:JOB (several train jobs: instances of one result set).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controllers: Option<Vec<String>>,
    /// eval: name of the result set (default: the controller's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub set_name: Option<String>,
    /// eval: grid preset, paper or quick (default paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<String>,
    /// eval: episodes per cell (default: the preset's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episodes: Option<u32>,
    /// eval: velocity_jump (default) or force_pulse.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<DisturbanceMode>,
    /// eval: skip the c50 extension beyond the largest magnitude.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub no_extension: Option<bool>,
    /// eval: the ground in `locoref eval --terrain`'s short spelling (its `terrain.*`
    /// overrides come before `sets`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub terrain: Option<String>,
    /// eval: direction set, as `locoref eval --directions` (cardinal, horizontal:N, vectors).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub directions: Option<String>,
    /// eval: pulse durations (s) of a force-pulse duration sweep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub durations: Option<Vec<f64>>,
    /// eval: measure the return to the commanded motion of surviving episodes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovery: Option<bool>,
    /// eval: undisturbed full trajectories for the nominal characteristics (default 5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal: Option<u32>,
    /// report: eval jobs to compare (the first is the reference of the c50 deltas).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub results: Option<Vec<String>>,
    /// report: also a study's outputs; `ablation`: `locoref report-ablation` of the results
    /// (the first the unablated reference, the others the arms): Fig. 5, Fig. 6, the arm table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub study: Option<ReportStudy>,
}

/// A report job's study beyond the side-by-side comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReportStudy {
    /// The channel-ablation study (`locoref report-ablation`).
    Ablation,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanFile {
    #[serde(default)]
    job: Vec<RawJob>,
}

/// A train job: PPO from a configuration into `OUT/<job>/`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainTask {
    /// Configuration file (`None`: the built-in defaults, the paper's recipe).
    pub config: Option<PathBuf>,
    /// Seed of the run.
    pub seed: u64,
    /// `key=value` overrides.
    pub sets: Vec<String>,
    /// An action group held neutral through training (a channel ablation).
    pub ablation: Option<ActionGroup>,
    /// Transitions between progress evaluations (0: none).
    pub progress_every: u64,
    /// Episodes per cell of the progress evaluations' quick grid.
    pub progress_episodes: u32,
    /// The train job whose final policy this one starts from.
    pub init_from: Option<String>,
}

/// An eval job: the disturbance grid of one result set into `OUT/<job>/`.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalTask {
    /// Configuration file (`None`: a policy's stored one, else the built-in defaults).
    pub config: Option<PathBuf>,
    /// Base seed of the episode seeds.
    pub seed: u64,
    /// `key=value` overrides.
    pub sets: Vec<String>,
    /// backbone, mpc, or train jobs (several: the instances of one result set).
    pub controllers: Vec<ControllerRef>,
    /// Name of the result set (default: the controller's).
    pub set_name: Option<String>,
    /// Grid preset: paper or quick.
    pub grid: String,
    /// Episodes per cell (default: the preset's).
    pub episodes: Option<u32>,
    /// How the disturbance is applied.
    pub disturbance: DisturbanceMode,
    /// Skip the c50 extension beyond the largest magnitude.
    pub no_extension: bool,
    /// Direction set (`None`: cardinal).
    pub directions: Option<String>,
    /// Pulse durations of a duration sweep (empty: one evaluation).
    pub durations: Vec<f64>,
    /// Measure recovery in surviving episodes.
    pub recovery: bool,
    /// Undisturbed full trajectories for the nominal characteristics.
    pub nominal: u32,
}

/// A report job: eval jobs' result sets side by side into `OUT/<job>/`.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportTask {
    /// The eval jobs (the first is the reference of the c50 deltas).
    pub results: Vec<String>,
    /// The study whose outputs the job writes as well.
    pub study: Option<ReportStudy>,
}

/// What a job does, with its kind's parameters.
#[derive(Debug, Clone, PartialEq)]
pub enum Task {
    /// Training.
    Train(TrainTask),
    /// Evaluation.
    Eval(EvalTask),
    /// Comparison.
    Report(ReportTask),
}

/// One job of a plan: its name, its explicit dependencies and its task.
#[derive(Debug, Clone, PartialEq)]
pub struct JobSpec {
    /// Unique name; also the job's folder.
    pub name: String,
    /// Jobs named in `after`.
    pub after: Vec<String>,
    /// What the job does.
    pub task: Task,
    /// The table as the plan spells it (what `job.json` records).
    pub raw: RawJob,
}

impl JobSpec {
    /// The job's kind.
    pub fn kind(&self) -> JobKind {
        match self.task {
            Task::Train(_) => JobKind::Train,
            Task::Eval(_) => JobKind::Eval,
            Task::Report(_) => JobKind::Report,
        }
    }

    /// The configuration file of a train or eval job.
    pub fn config(&self) -> Option<&Path> {
        match &self.task {
            Task::Train(t) => t.config.as_deref(),
            Task::Eval(e) => e.config.as_deref(),
            Task::Report(_) => None,
        }
    }

    /// The `key=value` overrides of a train or eval job.
    pub fn sets(&self) -> &[String] {
        match &self.task {
            Task::Train(t) => &t.sets,
            Task::Eval(e) => &e.sets,
            Task::Report(_) => &[],
        }
    }
}

/// A validated plan: jobs in file order and the indices each depends on.
pub struct Plan {
    /// Jobs in file order.
    pub jobs: Vec<JobSpec>,
    /// Dependencies of each job (explicit `after` plus what it reads), as job indices.
    pub deps: Vec<Vec<usize>>,
}

/// A controller string of an eval job: backbone, mpc or train:JOB.
pub fn parse_controller(s: &str) -> Result<ControllerRef, String> {
    ControllerRef::parse_accepting(s, RefForm::PLAN)
}

/// An ablation's action group (`body-velocity` and `body_velocity` alike).
pub fn parse_ablation(s: &str) -> Result<ActionGroup, String> {
    toml::Value::String(s.replace('-', "_"))
        .try_into::<ActionGroup>()
        .map_err(|_| {
            format!("ablation `{s}` must be one of foothold, body_velocity, force, height, cadence")
        })
}

/// Refuses keys that belong to another kind of job.
fn check_keys(what: &str, j: &RawJob) -> Result<(), String> {
    use JobKind::{Eval, Report, Train};
    let keys: [(&str, bool, &[JobKind]); 20] = [
        ("config", j.config.is_some(), &[Train, Eval]),
        ("seed", j.seed.is_some(), &[Train, Eval]),
        ("sets", !j.sets.is_empty(), &[Train, Eval]),
        ("ablation", j.ablation.is_some(), &[Train]),
        ("progress_every", j.progress_every.is_some(), &[Train]),
        ("init_from", j.init_from.is_some(), &[Train]),
        ("terrain", j.terrain.is_some(), &[Eval]),
        ("progress_episodes", j.progress_episodes.is_some(), &[Train]),
        ("controllers", j.controllers.is_some(), &[Eval]),
        ("set_name", j.set_name.is_some(), &[Eval]),
        ("grid", j.grid.is_some(), &[Eval]),
        ("episodes", j.episodes.is_some(), &[Eval]),
        ("disturbance", j.disturbance.is_some(), &[Eval]),
        ("no_extension", j.no_extension.is_some(), &[Eval]),
        ("directions", j.directions.is_some(), &[Eval]),
        ("durations", j.durations.is_some(), &[Eval]),
        ("recovery", j.recovery.is_some(), &[Eval]),
        ("nominal", j.nominal.is_some(), &[Eval]),
        ("results", j.results.is_some(), &[Report]),
        ("study", j.study.is_some(), &[Report]),
    ];
    for (key, set, kinds) in keys {
        if set && !kinds.contains(&j.kind) {
            let names: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
            return Err(format!(
                "{what}: key `{key}` applies only to {} jobs",
                names.join("/")
            ));
        }
    }
    Ok(())
}

/// Job names, checked: [a-z0-9_-], each once.
fn name_index(jobs: &[RawJob]) -> Result<BTreeMap<&str, usize>, String> {
    let mut m = BTreeMap::new();
    for (i, j) in jobs.iter().enumerate() {
        let ok = !j.name.is_empty()
            && j.name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-');
        if !ok {
            return Err(format!(
                "job name `{}` must be non-empty and use only a-z, 0-9, _ and -",
                j.name
            ));
        }
        if m.insert(j.name.as_str(), i).is_some() {
            return Err(format!("job name `{}` is used twice", j.name));
        }
    }
    Ok(m)
}

/// The index of the job a reference names, checked to be of `kind`; `label` says where the
/// reference was written (e.g. "init_from `train:x`") for the error.
fn referenced_job(
    what: &str,
    label: &str,
    name: &str,
    kind: JobKind,
    jobs: &[RawJob],
    index: &BTreeMap<&str, usize>,
) -> Result<usize, String> {
    let &k = index
        .get(name)
        .ok_or_else(|| format!("{what}: {label}: there is no job named `{name}`"))?;
    if jobs[k].kind != kind {
        return Err(format!(
            "{what}: {label}: job `{name}` is {} job, not {} job",
            jobs[k].kind.with_article(),
            kind.with_article()
        ));
    }
    Ok(k)
}

/// The typed task of a checked table, and the jobs it reads (beyond `after`).
fn task_of(
    what: &str,
    j: &RawJob,
    jobs: &[RawJob],
    index: &BTreeMap<&str, usize>,
) -> Result<(Task, Vec<usize>), String> {
    let mut reads = Vec::new();
    let task = match j.kind {
        JobKind::Train => Task::Train(train_task(what, j, jobs, index, &mut reads)?),
        JobKind::Eval => Task::Eval(eval_task(what, j, jobs, index, &mut reads)?),
        JobKind::Report => Task::Report(report_task(what, j, jobs, index, &mut reads)?),
    };
    Ok((task, reads))
}

/// A train table's task; the job named by `init_from` is pushed to `reads`.
fn train_task(
    what: &str,
    j: &RawJob,
    jobs: &[RawJob],
    index: &BTreeMap<&str, usize>,
    reads: &mut Vec<usize>,
) -> Result<TrainTask, String> {
    let ablation = j
        .ablation
        .as_deref()
        .map(parse_ablation)
        .transpose()
        .map_err(|e| format!("{what}: {e}"))?;
    if j.progress_episodes == Some(0) {
        return Err(format!("{what}: progress_episodes must be at least 1"));
    }
    let init_from = match &j.init_from {
        None => None,
        Some(r) => {
            let t = r
                .strip_prefix("train:")
                .ok_or_else(|| format!("{what}: init_from must be train:JOB, got `{r}`"))?;
            let label = format!("init_from `{r}`");
            let k = referenced_job(what, &label, t, JobKind::Train, jobs, index)?;
            if t == j.name {
                return Err(format!("{what}: init_from names the job itself"));
            }
            reads.push(k);
            Some(t.to_string())
        }
    };
    Ok(TrainTask {
        config: j.config.clone(),
        seed: j.seed.unwrap_or(0),
        sets: j.sets.clone(),
        ablation,
        progress_every: j.progress_every.unwrap_or(DEFAULT_PROGRESS_EVERY),
        progress_episodes: j.progress_episodes.unwrap_or(DEFAULT_PROGRESS_EPISODES),
        init_from,
    })
}

/// An eval table's task; every `train:JOB` controller's job is pushed to `reads` (an eval
/// depends on the policies it reads: an implicit `after`).
fn eval_task(
    what: &str,
    j: &RawJob,
    jobs: &[RawJob],
    index: &BTreeMap<&str, usize>,
    reads: &mut Vec<usize>,
) -> Result<EvalTask, String> {
    let cs = j
        .controllers
        .as_ref()
        .filter(|c| !c.is_empty())
        .ok_or_else(|| format!("{what}: needs controllers = [...]"))?;
    let mut controllers = Vec::new();
    for c in cs {
        let r = parse_controller(c).map_err(|e| format!("{what}: {e}"))?;
        if let ControllerRef::TrainJob(t) = &r {
            let label = format!("controller `{c}`");
            reads.push(referenced_job(
                what,
                &label,
                t,
                JobKind::Train,
                jobs,
                index,
            )?);
        }
        controllers.push(r);
    }
    if cs.len() > 1 && reads.len() != cs.len() {
        return Err(format!(
            "{what}: several controllers are instances of one result set: all must be train:JOB"
        ));
    }
    let grid = j.grid.clone().unwrap_or_else(|| "paper".into());
    if grid != "paper" && grid != "quick" {
        return Err(format!(
            "{what}: grid must be \"paper\" or \"quick\", got \"{grid}\""
        ));
    }
    if j.episodes == Some(0) {
        return Err(format!("{what}: episodes must be at least 1"));
    }
    let durations = j.durations.clone().unwrap_or_default();
    let disturbance = locoref_eval::job::sweep_disturbance(
        j.disturbance.unwrap_or(DisturbanceMode::VelocityJump),
        &durations,
    )
    .map_err(|e| format!("{what}: {e}"))?;
    // the direction set parses for the job's disturbance
    locoref_eval::job::grid_for(
        &grid,
        j.episodes,
        j.no_extension.unwrap_or(false),
        disturbance,
        j.directions.as_deref(),
    )
    .map_err(|e| format!("{what}: {e}"))?;
    let sets = crate::eval::terrain_sets(j.terrain.as_deref(), j.sets.clone())
        .map_err(|e| format!("{what}: {e}"))?;
    Ok(EvalTask {
        config: j.config.clone(),
        seed: j.seed.unwrap_or(0),
        sets,
        controllers,
        set_name: j.set_name.clone(),
        grid,
        episodes: j.episodes,
        disturbance,
        no_extension: j.no_extension.unwrap_or(false),
        nominal: j.nominal.unwrap_or(5),
        directions: j.directions.clone(),
        durations,
        recovery: j.recovery.unwrap_or(false),
    })
}

/// A report table's task; every eval job in `results` is pushed to `reads`.
fn report_task(
    what: &str,
    j: &RawJob,
    jobs: &[RawJob],
    index: &BTreeMap<&str, usize>,
    reads: &mut Vec<usize>,
) -> Result<ReportTask, String> {
    let rs = j
        .results
        .as_ref()
        .filter(|r| !r.is_empty())
        .ok_or_else(|| format!("{what}: needs results = [eval jobs]"))?;
    for r in rs {
        reads.push(referenced_job(
            what,
            "results",
            r,
            JobKind::Eval,
            jobs,
            index,
        )?);
    }
    if j.study == Some(ReportStudy::Ablation) && rs.len() < 2 {
        return Err(format!(
            "{what}: study = \"ablation\" needs the reference and at least one arm in results"
        ));
    }
    Ok(ReportTask {
        results: rs.clone(),
        study: j.study,
    })
}

impl Plan {
    /// Reads and validates a plan file.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = locoref_io::read_text_limited(path, "plan", locoref_io::MAX_TEXT_FILE_BYTES)
            .map_err(|e| format!("cannot read plan {}: {}", path.display(), e.reason()))?;
        Self::parse(&text).map_err(|e| format!("plan {}: {e}", path.display()))
    }

    /// Parses and validates a plan: keys, kinds, names, references, dependencies and cycles.
    pub fn parse(text: &str) -> Result<Self, String> {
        let file: PlanFile = toml::from_str(text).map_err(|e| e.to_string())?;
        let raw = file.job;
        if raw.is_empty() {
            return Err("the plan has no [[job]] tables".into());
        }
        let index = name_index(&raw)?;
        let mut jobs = Vec::with_capacity(raw.len());
        let mut deps = Vec::with_capacity(raw.len());
        for j in &raw {
            let what = format!("job `{}` ({})", j.name, j.kind.name());
            check_keys(&what, j)?;
            let mut d: Vec<usize> = Vec::new();
            for a in &j.after {
                let &k = index.get(a.as_str()).ok_or_else(|| {
                    format!("{what}: after = [..., \"{a}\"]: there is no job named `{a}`")
                })?;
                if a == &j.name {
                    return Err(format!("{what}: after names the job itself"));
                }
                d.push(k);
            }
            let (task, reads) = task_of(&what, j, &raw, &index)?;
            d.extend(reads);
            d.sort_unstable();
            d.dedup();
            deps.push(d);
            jobs.push(JobSpec {
                name: j.name.clone(),
                after: j.after.clone(),
                task,
                raw: j.clone(),
            });
        }
        let plan = Plan { jobs, deps };
        plan.check_cycles()?;
        Ok(plan)
    }

    /// Refuses dependency cycles, naming the jobs on the cycle.
    fn check_cycles(&self) -> Result<(), String> {
        // 0 unvisited, 1 on the stack, 2 finished
        fn visit(
            p: &Plan,
            i: usize,
            mark: &mut [u8],
            stack: &mut Vec<usize>,
        ) -> Result<(), String> {
            mark[i] = 1;
            stack.push(i);
            for &d in &p.deps[i] {
                if mark[d] == 1 {
                    let from = stack.iter().position(|&s| s == d).unwrap_or(0);
                    let mut names: Vec<&str> = stack[from..]
                        .iter()
                        .map(|&s| p.jobs[s].name.as_str())
                        .collect();
                    names.push(&p.jobs[d].name);
                    return Err(format!("dependency cycle: {}", names.join(" -> ")));
                }
                if mark[d] == 0 {
                    visit(p, d, mark, stack)?;
                }
            }
            stack.pop();
            mark[i] = 2;
            Ok(())
        }
        let mut mark = vec![0u8; self.jobs.len()];
        for i in 0..self.jobs.len() {
            if mark[i] == 0 {
                visit(self, i, &mut mark, &mut Vec::new())?;
            }
        }
        Ok(())
    }
}
