"""Puts an sbx PPO run (examples/sbx_ppo.py) beside a `locoref train` run at equal transitions:
a markdown table per iteration and a figure of reward per step and falls per 1000 transitions.

    python examples/compare_sbx.py --sbx runs/sbx-s0 --locoref runs/ppo-s0 --out docs/results/sbx-vs-locoref
"""

import argparse
import json
from pathlib import Path


def rows(path):
    return [json.loads(line) for line in (Path(path) / "metrics.jsonl").read_text().splitlines() if line.strip()]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sbx", required=True)
    ap.add_argument("--locoref", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    s, l = rows(args.sbx), rows(args.locoref)
    by_t = {r["transitions"]: r for r in l}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    lines = ["| transitions | reward/step sbx | reward/step locoref | falls/1k sbx | falls/1k locoref | ep. length sbx | ep. length locoref |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    pairs = []
    fmt = lambda v, d: "-" if v is None else f"{v:.{d}f}"
    for r in s:
        m = by_t.get(r["transitions"])
        if m is None:
            continue
        pairs.append((r, m))
        lines.append(f"| {r['transitions']} | {fmt(r['mean_reward'], 4)} | {fmt(m['mean_reward'], 4)} | "
                     f"{fmt(r['falls_per_1000_transitions'], 3)} | {fmt(m['falls_per_1000_transitions'], 3)} | "
                     f"{fmt(r['mean_episode_length'], 0)} | {fmt(m.get('mean_episode_length'), 0)} |")
    (out / "comparison.md").write_text("\n".join(lines) + "\n")
    (out / "comparison.json").write_text(json.dumps(
        [{"transitions": r["transitions"], "sbx": r, "locoref": {k: m.get(k) for k in (
            "mean_reward", "falls_per_1000_transitions", "mean_episode_length", "approx_kl",
            "policy_std")}} for r, m in pairs], indent=1) + "\n")
    print("\n".join(lines))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no figure")
        return
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    t = [r["transitions"] / 1e6 for r, _ in pairs]
    for k, (key, label) in enumerate([("mean_reward", "reward per step"),
                                      ("falls_per_1000_transitions", "falls per 1000 transitions")]):
        ax[k].plot(t, [r[key] for r, _ in pairs], "o-", label="sbx PPO (SB3 in JAX)")
        ax[k].plot(t, [m[key] for _, m in pairs], "s-", label="locoref train")
        ax[k].set_xlabel("transitions (M)")
        ax[k].set_ylabel(label)
        ax[k].grid(alpha=0.3)
    ax[0].legend()
    fig.tight_layout()
    fig.savefig(out / "comparison.png", dpi=110)


if __name__ == "__main__":
    main()
