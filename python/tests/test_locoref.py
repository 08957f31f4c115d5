"""The locoref Python package: spaces, the step/reset contract and both autoreset modes,
determinism, send/recv, errors, gymnasium's own checker and wrappers, controllers, the
evaluation protocol and a Rust-trained policy round trip."""

import inspect
import json
import os
import re
import subprocess
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import locoref

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("LOCOREF_BIN", REPO / "target" / "release" / "locoref"))

# Pushes of 4-8 m/s every 0.1 s: episodes end by falls within a second.
FALLING = {
    "env.disturbance.enabled": True,
    "env.disturbance.interval": 0.1,
    "env.disturbance.skip_probability": 0.0,
    "env.disturbance.upper_half_probability": 1.0,
    "env.disturbance.ceilings": [8.0],
    "env.disturbance.switch_transitions": [],
}


def binary():
    if not BIN.exists():
        pytest.skip(f"{BIN} is not built (cargo build --release)")
    return str(BIN)


def pattern(n, a, step):
    i = np.arange(n * a, dtype=np.int64)
    return ((((i * 7 + step * 13) % 17) / 17.0 - 0.5) * 0.4).astype(np.float32).reshape(n, a)


def rollout(env, steps=12):
    obs, _ = env.reset(seed=5)
    trace = [obs]
    for k in range(steps):
        o, r, te, tr, _ = env.step(pattern(env.num_envs, env.single_action_space.shape[0], k))
        trace += [o, r, te.astype(np.float32), tr.astype(np.float32)]
    return trace


def same(a, b):
    return all(np.array_equal(x, y) for x, y in zip(a, b)) and len(a) == len(b)


# -- spaces and dtypes -------------------------------------------------------------------------

def test_spaces_and_dtypes_follow_the_paper_dimensions():
    env = locoref.VectorEnv(3, threads=1)
    assert env.single_observation_space.shape == (54,)
    assert env.single_action_space.shape == (25,)
    assert env.observation_space.shape == (3, 54) and env.action_space.shape == (3, 25)
    assert np.all(env.single_action_space.low == -1) and np.all(env.single_action_space.high == 1)
    assert env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (3, 54) and info == {}
    o, r, te, tr, infos = env.step(np.zeros((3, 25), np.float32))
    assert o.dtype == np.float32 and r.dtype == np.float32
    assert te.dtype == np.bool_ and tr.dtype == np.bool_ and r.shape == (3,)
    assert env.observation_space.contains(o)
    assert set(infos["reward_terms"]) >= {"v_x", "height", "_v_x"}
    joint = locoref.VectorEnv(2, driver="joint", threads=1)
    assert joint.single_observation_space.shape == (48,)
    assert joint.single_action_space.shape == (12,)
    assert joint.single_action_space.high[0] == 100.0
    assert len(joint.reward_term_names) == 15
    mpc = locoref.VectorEnv(1, driver="mpc", threads=1)
    assert mpc.driver == "mpc" and mpc.single_action_space.shape == (25,)
    mpc.reset(seed=0)
    assert not mpc.step(np.zeros((1, 25), np.float32))[2].any()


# -- the step/reset contract -------------------------------------------------------------------

def test_same_step_autoreset_returns_the_next_first_observation_and_the_final_one_in_infos():
    env = locoref.VectorEnv(2, threads=1, overrides={"env.time_limit": 0.05,
                                                      "env.random_initial_time": False})
    env.reset(seed=1)
    for k in range(5):
        o, r, te, tr, infos = env.step(np.zeros((2, 25), np.float32))
    # 5 policy steps of 10 ms reach the 0.05 s limit
    assert tr.all() and not te.any()
    assert infos["_final_obs"].all() and infos["_final_info"].all()
    assert list(infos["final_info"]["episode_length"]) == [5, 5]
    for i in range(2):
        final = infos["final_obs"][i]
        assert final.shape == (54,) and not np.array_equal(final, o[i])
    # the next episode continues from the returned observation
    o2, *_ = env.step(np.zeros((2, 25), np.float32))
    assert o2.shape == (2, 54)


def test_falls_terminate_with_their_criterion_and_the_pushes_are_reported():
    env = locoref.VectorEnv(4, threads=2, overrides=FALLING)
    env.reset(seed=2)
    fell, pushed = 0, 0
    for _ in range(150):
        o, r, te, tr, infos = env.step(np.zeros((4, 25), np.float32))
        pushed += int(infos["_disturbance_dv_b"].sum())
        for i in np.flatnonzero(infos["_disturbance_dv_b"]):
            dv = infos["disturbance_dv_b"][i]
            assert 4.0 - 1e-5 <= np.abs(dv).sum() <= 8.0 + 1e-5
        for i in np.flatnonzero(te):
            assert infos["fall_reason"][i] in {"base_contact", "roll", "pitch", "non_finite"}
            assert infos["final_info"]["fall_reason"][i] == infos["fall_reason"][i]
            fell += 1
        assert all(infos["fall_reason"][i] is None for i in np.flatnonzero(~te))
    assert fell >= 4 and pushed >= 4


def test_next_step_autoreset_resets_one_step_later_and_matches_same_step():
    kw = dict(threads=1, overrides={"env.time_limit": 0.05, "env.random_initial_time": False})
    same_env = locoref.VectorEnv(2, **kw)
    next_env = locoref.VectorEnv(2, autoreset_mode="NextStep", **kw)
    assert next_env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    same_env.reset(seed=4)
    next_env.reset(seed=4)
    a = np.zeros((2, 25), np.float32)
    for _ in range(4):
        s = same_env.step(a)
        n = next_env.step(a)
        assert np.array_equal(s[0], n[0])
    s_obs, _, _, s_tr, s_inf = same_env.step(a)
    n_obs, n_rew, _, n_tr, n_inf = next_env.step(a)
    assert s_tr.all() and n_tr.all()
    # NEXT_STEP returns the final observation now ...
    assert np.array_equal(n_obs, np.stack(list(s_inf["final_obs"])))
    assert list(n_inf["episode_length"]) == [5, 5]
    # ... and the reset observation at the next step, with zero reward and no end
    r_obs, r_rew, r_te, r_tr, _ = next_env.step(a)
    assert np.array_equal(r_obs, s_obs)
    assert not r_te.any() and not r_tr.any() and np.all(r_rew == 0)
    # then both continue identically
    assert np.array_equal(same_env.step(a)[0], next_env.step(a)[0])


def test_a_seeded_rollout_is_reproducible_across_resets_and_thread_counts():
    one = rollout(locoref.VectorEnv(4, seed=0, threads=1))
    two = rollout(locoref.VectorEnv(4, seed=9, threads=2))
    assert same(one, two)  # reset(seed=5) replaces the construction seed
    other = locoref.VectorEnv(4, seed=0, threads=1)
    other.reset(seed=6)
    o6 = other.step(np.zeros((4, 25), np.float32))[0]
    assert not np.array_equal(o6, one[1])


def test_send_recv_is_equivalent_to_step():
    sync = locoref.VectorEnv(4, threads=2)
    asyn = locoref.VectorEnv(4, threads=2, batch_size=2)
    sync.reset(seed=3)
    asyn.reset(seed=3)
    for k in range(3):
        a = pattern(4, 25, k)
        o, r, te, tr, _ = sync.step(a)
        asyn.send(a)
        rows = {}
        for _ in range(2):
            bo, br, bte, btr, binf = asyn.recv()
            assert bo.shape == (2, 54)
            for j, e in enumerate(binf["env_id"]):
                rows[int(e)] = (bo[j], br[j])
        assert sorted(rows) == [0, 1, 2, 3]
        for e in range(4):
            assert np.array_equal(rows[e][0], o[e]) and rows[e][1] == r[e]
    with pytest.raises(ValueError, match="in flight"):
        asyn.send(np.zeros((1, 25), np.float32), [0])
        asyn.send(np.zeros((1, 25), np.float32), [0])


# -- errors --------------------------------------------------------------------------------------

def test_bad_input_is_a_value_error_that_names_the_problem():
    env = locoref.VectorEnv(3, threads=1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 25\)"):
        env.step(np.zeros((3, 24), np.float32))
    with pytest.raises(ValueError, match=r"floating-point array of shape \(3, 25\).*int64"):
        env.step(np.zeros((3, 25), np.int64))
    bad = np.zeros((3, 25), np.float32)
    bad[2, 7] = np.nan
    with pytest.raises(ValueError, match=r"environment 2 \(channel 7\)"):
        env.step(bad)
    # a refused step changed nothing: the same step afterwards equals a fresh env's
    ref = locoref.VectorEnv(3, threads=1)
    ref.reset(seed=0)
    assert np.array_equal(env.step(np.zeros((3, 25)))[0], ref.step(np.zeros((3, 25)))[0])
    with pytest.raises(ValueError, match="unknown key `no_such_key`"):
        locoref.VectorEnv(2, overrides={"env.no_such_key": 1})
    with pytest.raises(ValueError, match="does not exist"):
        locoref.VectorEnv(2, config="/nonexistent/config.toml")
    with pytest.raises(ValueError, match="driver must be one of"):
        locoref.VectorEnv(2, driver="legs")
    with pytest.raises(ValueError, match="num_envs"):
        locoref.VectorEnv(0)


def test_a_corrupt_checkpoint_is_a_value_error(tmp_path):
    p = tmp_path / "bad.safetensors"
    p.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00{not json}......")
    with pytest.raises(ValueError, match="bad.safetensors"):
        locoref.Policy.load(p)
    with pytest.raises(ValueError, match="does not exist"):
        locoref.Policy.load(tmp_path / "missing.safetensors")


# -- gymnasium's own clients --------------------------------------------------------------------

def test_the_single_env_passes_gymnasiums_env_checker_without_warnings():
    from gymnasium.utils.env_checker import check_env

    env = locoref.Go2Env()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    assert [str(w.message) for w in caught] == []
    made = gym.make("locoref/Go2Structured-v0")
    obs, _ = made.reset(seed=0)
    assert obs.shape == (54,)
    obs, r, te, tr, info = made.step(made.action_space.sample())
    assert isinstance(r, float) and "reward_terms" in info
    assert gym.make("locoref/Go2Joint-v0").observation_space.shape == (48,)


def test_the_single_env_ends_without_autoreset():
    env = locoref.Go2Env(overrides={"env.time_limit": 0.03})
    env.reset(seed=0)
    for _ in range(3):
        obs, r, te, tr, info = env.step(np.zeros(25, np.float32))
    assert tr and info["episode_length"] == 3
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(25, np.float32))
    env.reset()
    env.step(np.zeros(25, np.float32))


def test_gymnasium_vector_wrappers_run_unchanged():
    from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

    env = RecordEpisodeStatistics(locoref.VectorEnv(
        2, threads=1, overrides={"env.time_limit": 0.05, "env.random_initial_time": False}))
    env.reset(seed=0)
    for _ in range(5):
        _, _, _, tr, infos = env.step(np.zeros((2, 25), np.float32))
    assert tr.all() and list(infos["episode"]["l"]) == [5, 5]
    assert len(env.return_queue) == 2
    norm = NormalizeObservation(locoref.VectorEnv(2, threads=1, autoreset_mode="NextStep"))
    obs, _ = norm.reset(seed=0)
    for _ in range(5):
        obs, *_ = norm.step(np.zeros((2, 25), np.float32))
    assert obs.shape == (2, 54) and np.all(np.isfinite(obs))
    assert norm.obs_rms.count > 5


# -- controllers, evaluation, policies -----------------------------------------------------------

def test_controller_episode_gives_the_figures_of_locoref_run(tmp_path):
    figures = locoref.Controller("backbone").episode(vx=0.6, duration=2.0, seed=3)
    out = tmp_path / "run.json"
    subprocess.run([binary(), "run", "--controller", "backbone", "--vx", "0.6", "--duration",
                    "2", "--seed", "3", "--json", str(out)], check=True, capture_output=True)
    cli = json.loads(out.read_text())
    assert set(figures) == set(cli)
    for k in cli:
        if k != "wall_seconds":
            assert figures[k] == cli[k], k
    assert figures["survived"] and abs(figures["mean_forward_speed"] - 0.6) < 0.1
    pushed = locoref.Controller("mpc").episode(duration=2.0, push=[0, 6.0, 0], push_time=1.0)
    assert pushed["controller"] == "mpc_wbic" and not pushed["survived"]
    with pytest.raises(ValueError, match="controller must be"):
        locoref.Controller("nonsense")


def test_proposed_runs_the_shipped_policy_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("LOCOREF_CACHE_DIR", str(tmp_path / "cache"))
    figures = locoref.Controller("proposed").episode(duration=2.0, seed=1)
    assert figures["survived"] and abs(figures["mean_forward_speed"] - 0.8) < 0.2, figures
    assert len(list((tmp_path / "cache" / "policies").iterdir())) == 1
    # the other two training seeds travel with it; a seed not carried names those that are
    seed2 = locoref.Controller("proposed:s2").episode(duration=2.0, seed=1)
    same_keys = [k for k in figures if k != "wall_seconds"]
    assert seed2["survived"], seed2
    assert [seed2[k] for k in same_keys] != [figures[k] for k in same_keys], "seed 2 is not seed 0"
    assert len(list((tmp_path / "cache" / "policies").iterdir())) == 2
    with pytest.raises(Exception, match=re.escape("seeds 0 to 2 (proposed:s0 ... proposed:s2)")):
        locoref.Controller("proposed:s3").episode(duration=1.0)
    with pytest.raises(Exception, match="no finished proposed run in " + re.escape(str(tmp_path.resolve()))):
        locoref.Controller("proposed:local").episode(duration=1.0)


def test_evaluate_runs_the_protocol_on_a_tiny_grid(tmp_path, capfd):
    summary = locoref.evaluate("backbone", out=tmp_path / "eval", grid="quick", episodes=1,
                               no_extension=True, nominal=1, threads=2)
    # a library call: progress on stderr, nothing on stdout (the report is in out)
    printed = capfd.readouterr()
    assert printed.out == ""
    assert "locoref eval: backbone" in printed.err, printed.err
    assert (tmp_path / "eval" / "report.md").exists()
    assert summary["controller"] == "backbone"
    assert 0.0 <= summary["grid_survival_percent"] <= 100.0
    assert summary["undisturbed_survival_percent"] == 100.0
    assert set(summary["c50"]) == {"forward", "backward", "left", "right", "up", "down"}
    assert (tmp_path / "eval" / "summary.json").exists()
    # a second call is answered from the per-cell cache with the same figures
    again = locoref.evaluate("backbone", out=tmp_path / "eval", grid="quick", episodes=1,
                             no_extension=True, nominal=1, threads=2, progress=False)
    assert again["grid_survival_percent"] == summary["grid_survival_percent"]
    assert capfd.readouterr() == ("", "")


def test_evaluate_takes_every_option_of_locoref_eval():
    """Every flag of `locoref eval --help` is a keyword of `locoref.evaluate` (dashes as
    underscores) or is listed in `EVAL_OPTIONS` with the keyword or reason it has instead."""
    from locoref._control import EVAL_OPTIONS
    text = subprocess.run([binary(), "eval", "--help"], capture_output=True, text=True,
                          check=True).stdout
    flags = set(re.findall(r"^\s+(?:-\w, )?--([a-z][a-z0-9-]*)", text, re.M)) - {"help"}
    assert {"controller", "directions", "durations", "recovery", "shard"} <= flags, flags
    keywords = set(inspect.signature(locoref.evaluate).parameters)
    for flag in sorted(flags):
        keyword = EVAL_OPTIONS.get(flag, flag.replace("-", "_"))
        if keyword is not None:
            assert keyword in keywords, f"locoref eval --{flag} has no keyword in evaluate"
    assert set(EVAL_OPTIONS) <= flags, "EVAL_OPTIONS names a flag locoref eval no longer has"


def test_evaluate_terrain_is_its_overrides(tmp_path):
    """`terrain=` is `locoref eval --terrain`: the same figures as its explicit overrides, and
    a bad spelling is an error naming it."""
    opts = dict(grid="quick", episodes=1, no_extension=True, nominal=0, threads=2,
                directions="1,0,0", progress=False)
    a = locoref.evaluate("backbone", out=tmp_path / "spec", terrain="slope:-10", **opts)
    b = locoref.evaluate("backbone", out=tmp_path / "sets", overrides=[
        "terrain.kind=slope", "terrain.angle_deg=10", "terrain.direction=down"], **opts)
    for key in ("grid_survival_percent", "undisturbed_survival_percent", "c50"):
        assert a[key] == b[key], key
    assert (tmp_path / "spec" / "results.json").read_bytes() == \
        (tmp_path / "sets" / "results.json").read_bytes()
    with pytest.raises(ValueError, match="hill:2"):
        locoref.evaluate("backbone", out=tmp_path / "bad", terrain="hill:2", **opts)


def test_evaluate_gives_the_cli_figures_for_kicks_directions_and_recovery(tmp_path):
    opts = dict(grid="quick", episodes=1, no_extension=True, nominal=1, threads=2,
                disturbance="angular_jump", directions="0,0,1", recovery=True)
    summary = locoref.evaluate("backbone", out=tmp_path / "py", progress=False, **opts)
    cli = tmp_path / "cli.json"
    subprocess.run([binary(), "eval", "--controller", "backbone", "--out", str(tmp_path / "cli"),
                    "--grid", "quick", "--episodes", "1", "--no-extension", "--nominal", "1",
                    "--threads", "2", "--disturbance", "angular-jump", "--directions", "0,0,1",
                    "--recovery", "--json", str(cli)], check=True, capture_output=True)
    expected = json.loads(cli.read_text())
    assert set(summary) == set(expected)
    for k in expected:
        if not k.startswith("wall"):
            assert summary[k] == expected[k], k
    for f in ["results.json", "report.md"]:  # the same results, recovery figures included
        a, b = (tmp_path / d / f for d in ("py", "cli"))
        assert "recovery" in a.read_text()
        if f == "results.json":
            strip = lambda t: {k: v for k, v in json.loads(t).items() if not k.startswith("wall")}
            assert strip(a.read_text()) == strip(b.read_text())
    assert (tmp_path / "py" / "recovery.svg").exists()
    with pytest.raises(ValueError, match="angular_jump"):
        locoref.evaluate("backbone", out=tmp_path / "x", disturbance="kick")
    with pytest.raises(ValueError, match="angular-jump"):
        locoref.evaluate("backbone", out=tmp_path / "x", disturbance="angular_jump",
                         durations=[0.1])


def test_the_namespace_is_the_api():
    public = {n for n in dir(locoref) if not n.startswith("_")}
    modules = {n for n in public if inspect.ismodule(getattr(locoref, n))}
    assert public - modules == set(locoref.__all__), public - modules ^ set(locoref.__all__)
    for n in modules:  # only the package's own submodules, no stdlib helpers
        assert getattr(locoref, n).__name__ == f"locoref.{n}", n


def test_report_gives_the_cli_figures_and_writes_the_comparison(tmp_path):
    quick = REPO / "docs" / "results" / "quick"
    sets = [quick / "backbone", quick / "mpc"]
    r = locoref.report(sets, out=tmp_path / "cmp")
    assert [s["controller"] for s in r["sets"]] == ["backbone", "mpc_wbic"]
    assert "## Grid survival" in r["markdown"]
    for f in ["comparison.md", "comparison.json", "survival.png", "c50_delta.svg"]:
        assert (tmp_path / "cmp" / f).exists(), f
    cli = tmp_path / "cli.json"
    subprocess.run([binary(), "report", *map(str, sets), "--json", str(cli)],
                   check=True, capture_output=True)
    md = r.pop("markdown")
    assert r == json.loads(cli.read_text())
    assert md == (tmp_path / "cmp" / "comparison.md").read_text()
    one = r["sets"][0]["instances"][0]
    assert one["undisturbed_episodes"] > 0 and "full_survival_through" in one
    with pytest.raises(ValueError, match="results must not be empty"):
        locoref.report([])
    with pytest.raises(ValueError, match="no-such-folder"):
        locoref.report(tmp_path / "no-such-folder")


def test_a_rust_trained_policy_acts_identically_from_python(tmp_path):
    run = tmp_path / "train"
    subprocess.run([binary(), "train", "--out", str(run), "--quiet", "--set", "train.envs=2",
                    "--set", "train.rollout_steps=8", "--set", "train.total_transitions=16",
                    "--set", "train.minibatch=8", "--set", "train.threads=1"],
                   check=True, capture_output=True)
    ck = run / "final.safetensors"
    policy = locoref.Policy.load(ck)
    assert (policy.obs_dim, policy.action_dim) == (54, 25)
    assert policy.metadata["seed"] == 0
    env = locoref.VectorEnv(5, threads=1)
    obs, _ = env.reset(seed=1)
    obs = np.concatenate([obs, env.step(np.zeros((5, 25)))[0]])
    actions = policy.act(obs)
    assert actions.dtype == np.float32 and actions.shape == (10, 25)
    assert np.all(np.abs(actions) <= policy.action_bound)
    (tmp_path / "obs.json").write_text(json.dumps(obs.astype(float).tolist()))
    out = tmp_path / "act.json"
    subprocess.run([binary(), "act", "--policy", str(ck), "--obs", str(tmp_path / "obs.json"),
                    "--json", str(out)], check=True, capture_output=True)
    rust = np.array(json.loads(out.read_text()), dtype=np.float32)
    assert np.array_equal(rust, actions)
    assert np.array_equal(policy.act(obs[0]), actions[0])
    with pytest.raises(ValueError, match=r"\(rows, 54\)"):
        policy.act(np.zeros((2, 53), np.float32))
    # the policy drives the structured env through Controller as well
    assert locoref.Controller(ck).episode(duration=0.5)["controller"].startswith("policy")
