"""The reproduction plan and the evaluation grid on a Ray cluster (``pip install ./python[ray]``).

``python -m locoref.ray reproduce --plan configs/reproduce-paper.toml --out DIR --address auto``
runs the jobs of a plan as Ray tasks: a train job is one task with ``--train-cpus`` CPUs, an eval
job is ``--shards`` tasks (``locoref eval --shard K/N``, one per share of the episodes) repeated
for each c50-extension step and then one task that writes the report, a report job is one task.
Jobs start when their dependencies have finished, in the plan's order. A task whose worker or
node dies is retried (``--max-retries``): a train job resumes from its newest checkpoint, an eval
shard from its stored shares. ``python -m locoref.ray eval ...`` runs one sharded grid.

The driver and every worker must see the output folder at the same path (a shared filesystem,
e.g. NFS, or a single machine), and the plan's relative ``config`` paths are resolved from the
driver's working directory, which must exist on the workers as well. Everything the tasks write
is the layout ``locoref reproduce`` writes, so a plan can be started on a workstation with
``locoref reproduce`` and continued here, or the other way round (not both at once: the driver
holds ``reproduce.lock`` as ``locoref reproduce`` does). ``locoref reproduce --status`` (or
``python -m locoref.ray reproduce --status``) shows the folder's state while it runs.

Sharded grids are bit-identical to the single-process grid: every episode depends only on its
cell and seed, so how the episodes are spread over shards and machines changes no number.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence

# No network from the workers or the driver: Ray's usage statistics stay off.
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

try:
    import ray
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "locoref.ray needs Ray: pip install './python[ray]' (or pip install 'ray>=2.9')"
    ) from e

from . import _native

__all__ = ["run_plan", "evaluate", "plan_status", "main"]

LOCK_FILE = "reproduce.lock"
TASK_DIR = ".ray"


def _atomic_write_json(path: str, value) -> None:
    tmp = f"{path}.{os.getpid()}.{time.monotonic_ns()}.tmp"
    with open(tmp, "w") as f:
        json.dump(value, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)


def _record_task(out: str, label: str) -> None:
    """Writes ``<out>/.ray/<label>.json``: the worker running the task (pid, host, node), its
    attempt number (retries and later rounds of a shard count up) and every earlier attempt."""
    d = os.path.join(out, TASK_DIR)
    os.makedirs(d, exist_ok=True)
    path = os.path.join(d, f"{label}.json")
    history = []
    try:
        with open(path) as f:
            history = list(json.load(f).get("history", []))
    except (OSError, ValueError, AttributeError):
        pass
    now = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "node_id": ray.get_runtime_context().get_node_id(),
        "started": time.time(),
    }
    history.append(now)
    _atomic_write_json(path, dict(now, attempt=len(history), history=history))


def _task_label(job: str, shard: Optional[str]) -> str:
    return job if shard is None else f"{job}.shard-{shard.replace('/', '-of-')}"


@ray.remote
def _plan_job_task(plan: str, out: str, job: str, threads: Optional[int],
                   shard: Optional[str], cwd: str) -> dict:
    """One job of a plan (or one shard of an eval job) on a worker."""
    os.chdir(cwd)
    _record_task(out, _task_label(job, shard))
    return json.loads(_native.run_plan_job(plan, out, job, threads, shard))


@ray.remote
def _eval_task(kwargs: dict, shard: Optional[str], cwd: str) -> dict:
    """`locoref eval` (one shard, or the final report) on a worker."""
    os.chdir(cwd)
    _record_task(kwargs["out"], _task_label("eval", shard))
    args = dict(kwargs)
    return json.loads(_native.evaluate(shard=shard, **args))


def _cause(e: BaseException) -> BaseException:
    """The job's own exception inside a Ray task error (its message, without Ray's traceback)."""
    c = getattr(e, "cause", None)
    return c if isinstance(c, BaseException) else e


def _check_controller(c: str) -> str:
    """The controller string as `locoref.evaluate` takes it, a policy's path made absolute for
    workers in other directories (the extension's grammar, shared with the CLI)."""
    return _native.controller_arg(c, "eval", True)


def plan_status(plan: str, out: str) -> dict:
    """The plan's status in ``out`` (what ``locoref reproduce --status --json`` writes)."""
    return json.loads(_native.plan_status(os.path.abspath(plan), os.path.abspath(out)))


def _live_lock(out: str) -> Optional[dict]:
    """The lock of another live runner of ``out`` (``pid``, ``jobs``, ``stopped``), or None:
    the same check ``locoref reproduce`` makes (its Rust implementation)."""
    held = _native.plan_lock_holder(out)
    return None if held is None else json.loads(held)


def _ensure_ray(address: Optional[str], num_cpus: Optional[int]) -> None:
    if ray.is_initialized():
        return
    if address in (None, "", "local"):
        ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=True)
    else:
        ray.init(address=address, log_to_driver=True)


def _cluster_cpus() -> int:
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def run_plan(plan: str, out: str, *, address: Optional[str] = None,
             num_cpus: Optional[int] = None, train_cpus: int = 2,
             shards: Optional[int] = None, shard_cpus: int = 1, max_retries: int = 3,
             poll_seconds: float = 30.0,
             log: Callable[[str], None] = lambda s: print(s, flush=True)) -> dict:
    """Runs every unfinished job of ``plan`` in ``out`` on Ray; returns the final status.

    ``address``: a running cluster ("auto", "HOST:PORT") or None for a local one with
    ``num_cpus``. Train jobs take ``train_cpus`` CPUs (their ``train.threads``); eval jobs run
    as ``shards`` tasks of ``shard_cpus`` CPUs each (default: the cluster's CPUs / shard_cpus);
    ``shards=1`` runs each eval as one task. Tasks whose worker dies are retried
    ``max_retries`` times; an error inside a job stops the run (other tasks are cancelled,
    finished work stays) and is raised as RuntimeError naming the job."""
    if train_cpus < 1 or shard_cpus < 1:
        raise ValueError("train_cpus and shard_cpus must be at least 1")
    if shards is not None and shards < 1:
        raise ValueError(f"shards must be at least 1, got {shards}")
    plan = os.path.abspath(plan)
    out = os.path.abspath(out)
    cwd = os.getcwd()
    st = plan_status(plan, out)  # parses the plan: errors name the field before any work
    holder = _live_lock(out)
    if holder is not None:
        raise RuntimeError(
            f"another runner (pid {holder['pid']}, job(s) {holder['jobs']}) "
            f"holds {os.path.join(out, LOCK_FILE)}; stop it first"
        )
    _ensure_ray(address, num_cpus)
    n_shards = shards if shards is not None else max(1, _cluster_cpus() // shard_cpus)
    os.makedirs(out, exist_ok=True)
    lock = os.path.join(out, LOCK_FILE)
    order = [j["name"] for j in st["jobs"]]
    kind = {j["name"]: j["kind"] for j in st["jobs"]}
    after = {j["name"]: list(j.get("after", [])) for j in st["jobs"]}
    running: Dict = {}  # ObjectRef -> (job, shard or None)
    rounds: Dict[str, dict] = {}  # eval job -> {"refs": set, "complete": bool, "final": bool}
    active: Dict[str, float] = {}  # job -> start time

    def write_lock():
        _native.write_plan_lock(out, sorted(active),
                                json.dumps({"driver": "ray", "host": socket.gethostname()}))

    def submit(job: str, shard: Optional[str], cpus: int, threads: Optional[int]):
        ref = _plan_job_task.options(num_cpus=cpus, max_retries=max_retries).remote(
            plan, out, job, threads, shard, cwd)
        running[ref] = (job, shard)
        return ref

    def start_round(job: str):
        if n_shards <= 1:
            rounds[job] = {"refs": set(), "complete": True, "final": True}
            rounds[job]["refs"].add(submit(job, None, shard_cpus, shard_cpus))
            return
        r = {"refs": set(), "complete": True, "final": False}
        rounds[job] = r
        for k in range(n_shards):
            r["refs"].add(submit(job, f"{k}/{n_shards}", shard_cpus, shard_cpus))

    write_lock()
    t0 = time.time()
    last_table = time.time()
    try:
        while True:
            st = plan_status(plan, out)
            state = {j["name"]: j["state"] for j in st["jobs"]}
            for j in st["jobs"]:
                if j["state"] == "blocked" and j["name"] not in active:
                    raise RuntimeError(f"job `{j['name']}` is blocked: {j.get('note', '')}")
            if all(s == "done" for s in state.values()):
                break
            for name in order:
                if state[name] == "done" or name in active:
                    continue
                if not all(state[d] == "done" for d in after[name]):
                    continue
                active[name] = time.time()
                if kind[name] == "train":
                    submit(name, None, train_cpus, train_cpus)
                    log(f"locoref.ray: train job `{name}` submitted ({train_cpus} CPUs)")
                elif kind[name] == "eval":
                    start_round(name)
                    log(f"locoref.ray: eval job `{name}` submitted as "
                        f"{n_shards if n_shards > 1 else 1} task(s) of {shard_cpus} CPU(s)")
                else:
                    submit(name, None, 1, 1)
                    log(f"locoref.ray: report job `{name}` submitted")
                write_lock()
            if not running:
                waiting = [n for n in order if state[n] != "done"]
                raise RuntimeError(f"nothing can run: jobs {waiting} wait on unfinished dependencies")
            ready, _ = ray.wait(list(running), num_returns=1, timeout=poll_seconds)
            for ref in ready:
                job, shard = running.pop(ref)
                try:
                    res = ray.get(ref)
                except Exception as e:  # a job's own error, or retries exhausted
                    where = f"job `{job}`" + (f" shard {shard}" if shard else "")
                    raise RuntimeError(f"{where}: {_cause(e)}") from e
                if kind[job] != "eval":
                    active.pop(job, None)
                    log(f"locoref.ray: {kind[job]} job `{job}` done "
                        f"({time.time() - t0:.0f} s since start)")
                else:
                    r = rounds[job]
                    r["refs"].discard(ref)
                    r["complete"] = r["complete"] and bool(res.get("complete", True))
                    if r["refs"]:
                        continue
                    if r["final"]:
                        active.pop(job, None)
                        rounds.pop(job)
                        log(f"locoref.ray: eval job `{job}` done ({time.time() - t0:.0f} s since start)")
                    elif r["complete"]:
                        # every cell merged: one task writes the results, report and figures
                        rounds[job] = {"refs": {submit(job, None, shard_cpus, shard_cpus)},
                                       "complete": True, "final": True}
                    else:
                        start_round(job)  # the next c50-extension step
                write_lock()
            if time.time() - last_table >= poll_seconds and active:
                last_table = time.time()
                for j in plan_status(plan, out)["jobs"]:
                    if j["name"] in active:
                        t = j.get("text", {})
                        log(f"locoref.ray:   {j['name']}: {t.get('progress', '-')}  "
                            f"{t.get('rate', '-')}  eta {t.get('eta', '-')}")
    except BaseException:
        for ref in list(running):
            ray.cancel(ref, force=True)
        raise
    finally:
        try:
            os.remove(lock)
        except OSError:
            pass
    log(f"locoref.ray: every job of {plan} is done in {out} ({time.time() - t0:.0f} s)")
    return plan_status(plan, out)


def evaluate(controllers: Sequence[str], *, out: str, shards: Optional[int] = None,
             shard_cpus: int = 1, address: Optional[str] = None,
             num_cpus: Optional[int] = None, max_retries: int = 3,
             log: Callable[[str], None] = lambda s: print(s, flush=True), **eval_args) -> dict:
    """One grid (``locoref eval``) as ``shards`` Ray tasks; returns the summary of
    ``locoref eval --json``. ``controllers``: backbone, mpc or policy:PATH strings;
    ``eval_args``: grid, episodes, no_extension, name, instance, seed, nominal, config
    (a path), overrides (a list of key=value), disturbance, directions, durations, recovery,
    terrain — as `locoref.evaluate`."""
    if shard_cpus < 1:
        raise ValueError("shard_cpus must be at least 1")
    if shards is not None and shards < 1:
        raise ValueError(f"shards must be at least 1, got {shards}")
    allowed = {"grid", "episodes", "no_extension", "name", "instance", "seed", "nominal",
               "config", "overrides", "disturbance", "directions", "durations", "recovery",
               "terrain"}
    unknown = set(eval_args) - allowed
    if unknown:
        raise ValueError(f"unknown evaluation argument(s) {sorted(unknown)}; known: {sorted(allowed)}")
    if isinstance(controllers, str):
        controllers = [controllers]
    if not controllers:
        raise ValueError("controllers must not be empty")
    controllers = [_check_controller(c) for c in controllers]
    out = os.path.abspath(out)
    kwargs = dict(eval_args)
    if kwargs.get("config") is not None:
        kwargs["config"] = os.path.abspath(os.fspath(kwargs["config"]))
    kwargs.update(controllers=list(controllers), out=out, threads=shard_cpus)
    _ensure_ray(address, num_cpus)
    n = shards if shards is not None else max(1, _cluster_cpus() // shard_cpus)
    task = _eval_task.options(max_retries=max_retries, num_cpus=shard_cpus)
    cwd = os.getcwd()
    t0 = time.time()
    rounds = 0
    while n > 1:
        rounds += 1
        refs = [task.remote(kwargs, f"{k}/{n}", cwd) for k in range(n)]
        try:
            res = ray.get(refs)
        except BaseException as e:
            for r in refs:
                ray.cancel(r, force=True)
            if isinstance(e, Exception):
                raise RuntimeError(f"grid shard: {_cause(e)}") from e
            raise
        waiting = sorted({c for r in res for c in r.get("waiting_cells", [])})
        log(f"locoref.ray: round {rounds}: {n} shards done in {time.time() - t0:.0f} s"
            + (f"; {len(waiting)} cell(s) need another round" if waiting else "; every cell merged"))
        if all(r.get("complete") for r in res):
            break
    try:
        summary = ray.get(task.remote(kwargs, None, cwd))
    except Exception as e:
        raise RuntimeError(f"grid report: {_cause(e)}") from e
    summary["shards"] = n
    summary["rounds"] = rounds
    summary["wall_seconds_total"] = time.time() - t0
    return summary


def _print_status(st: dict) -> None:
    jobs = st.get("jobs", [])
    w = max([len(j["name"]) for j in jobs] + [3])
    print(f"{'job':<{w}}  {'kind':<6}  {'state':<8}  {'progress':<28}  {'rate':>12}  {'eta':>9}  "
          f"{'plan eta':>10}  result")
    for j in jobs:
        t = j.get("text", {})
        print(f"{j['name']:<{w}}  {j['kind']:<6}  {j['state']:<8}  {t.get('progress', ''):<28}  "
              f"{t.get('rate', ''):>12}  {t.get('eta', ''):>9}  {t.get('plan_eta', '-'):>10}  "
              f"{t.get('result', '')}")
        if j.get("note"):
            print(f"{'':<{w}}  ^ {j['note']}")
    if st.get("plan_eta_note"):
        print(st["plan_eta_note"])


def main(argv: Optional[List[str]] = None) -> int:
    """Command line: ``python -m locoref.ray {reproduce,eval} ...``."""
    p = argparse.ArgumentParser(prog="python -m locoref.ray", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)

    def common(q):
        q.add_argument("--address", default=None,
                       help="Ray cluster: auto, HOST:PORT, or omit for a local one")
        q.add_argument("--num-cpus", type=int, default=None,
                       help="CPUs of the local cluster when --address is omitted")
        q.add_argument("--shards", type=int, default=None,
                       help="shards per eval grid (default: cluster CPUs / --shard-cpus)")
        q.add_argument("--shard-cpus", type=int, default=1, help="CPUs (threads) per eval shard")
        q.add_argument("--max-retries", type=int, default=3,
                       help="retries of a task whose worker or node dies")
        q.add_argument("--json", default=None, help="write the final status/summary as JSON")

    r = sub.add_parser("reproduce", help="run a reproduction plan's jobs as Ray tasks")
    r.add_argument("--plan", required=True)
    r.add_argument("--out", required=True)
    r.add_argument("--train-cpus", type=int, default=2, help="CPUs (train.threads) per train job")
    r.add_argument("--status", action="store_true", help="print the plan's status; run nothing")
    r.add_argument("--poll", type=float, default=60.0, help="seconds between progress lines")
    common(r)

    e = sub.add_parser("eval", help="one disturbance-survival grid, sharded over Ray tasks")
    e.add_argument("--controller", action="append", required=True,
                   help="backbone, mpc or policy:PATH (repeat for the instances of one set)")
    e.add_argument("--out", required=True)
    e.add_argument("--grid", default="paper")
    e.add_argument("--episodes", type=int, default=None)
    e.add_argument("--no-extension", action="store_true")
    e.add_argument("--name", default=None)
    e.add_argument("--instance", default=None)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--nominal", type=int, default=5)
    e.add_argument("--config", default=None)
    e.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    e.add_argument("--terrain", default=None, metavar="SPEC",
                   help="the ground, as locoref eval --terrain (plane, rough:A, slope:D, steps:H)")
    e.add_argument("--disturbance", default="velocity_jump",
                   choices=["velocity_jump", "force_pulse", "velocity-jump", "force-pulse"])
    common(e)
    a = p.parse_args(argv)
    try:
        if a.cmd == "reproduce":
            if a.status:
                st = plan_status(a.plan, a.out)
                _print_status(st)
            else:
                st = run_plan(a.plan, a.out, address=a.address, num_cpus=a.num_cpus,
                              train_cpus=a.train_cpus, shards=a.shards, shard_cpus=a.shard_cpus,
                              max_retries=a.max_retries, poll_seconds=a.poll)
                print(f"\nlocoref.ray: status of {a.out}")
                _print_status(st)
            result = st
        else:
            result = evaluate(a.controller, out=a.out, shards=a.shards, shard_cpus=a.shard_cpus,
                              address=a.address, num_cpus=a.num_cpus, max_retries=a.max_retries,
                              grid=a.grid, episodes=a.episodes, no_extension=a.no_extension,
                              name=a.name, instance=a.instance, seed=a.seed, nominal=a.nominal,
                              config=a.config, overrides=a.overrides, terrain=a.terrain,
                              disturbance=a.disturbance.replace("-", "_"))
            print(f"locoref.ray eval: grid survival {result['grid_survival_percent']:.2f} % "
                  f"({result['shards']} shards, {result['rounds']} round(s), "
                  f"{result['wall_seconds_total']:.1f} s); results in {a.out}")
        if a.json:
            _atomic_write_json(a.json, result)
    except (RuntimeError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    # Run through the importable module so Ray pickles the tasks by reference, not by value.
    from locoref.ray import main as _main

    sys.exit(_main())
