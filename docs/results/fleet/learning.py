"""The success curves of docs/results/fleet/learning.sh: one node over two environments against
two robots feeding one learner, per window of 4,000 steps in all (a robot's own step count
doubled: the two step alike), the table printed and drawn into DIR/learning.png.

    .venv/bin/python docs/results/fleet/learning.py runs/fleet-learning/0
"""

import csv
import sys
from pathlib import Path

WINDOW = 4000


def episodes(path: Path, scale: int):
    with open(path) as f:
        return [(int(r["end_step"]) * scale, int(r["success"])) for r in csv.DictReader(f)]


def windows(eps, total):
    out = []
    for start in range(0, total, WINDOW):
        inside = [s for step, s in eps if start < step <= start + WINDOW]
        out.append((start + WINDOW, len(inside), sum(inside) / len(inside) if inside else float("nan")))
    return out


def main() -> None:
    d = Path(sys.argv[1])
    local = episodes(d / "local-episodes.csv", 1)
    remote = episodes(d / "r1-episodes.csv", 2) + episodes(d / "r2-episodes.csv", 2)
    total = max(step for step, _ in local + remote)
    lw, rw = windows(local, total), windows(remote, total)
    print("| steps (all) | local: episodes, success | 2 robots: episodes, success |")
    print("|---|---|---|")
    for (end, ln, ls), (_, rn, rs) in zip(lw, rw):
        print(f"| {end:,} | {ln}, {100 * ls:.0f} % | {rn}, {100 * rs:.0f} % |")
    import json

    learner = json.load(open(d / "learner.json"))
    print(f"the learner stored {learner['steps']:,} steps in {learner['update_rounds']:,} update rounds")
    local_summary = json.load(open(d / "local.json"))
    print(f"the local node: {local_summary['agent_steps']:,} steps, {local_summary['update_rounds']:,} update rounds")
    for name, eps in [("local", local), ("2 robots", remote)]:
        last = sorted(eps)[-50:]
        print(f"{name}: {len(eps)} episodes, last 50 {100 * sum(s for _, s in last) / max(1, len(last)):.0f} % success")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name, w in [("one node, 2 environments", lw), ("2 robots, one learner", rw)]:
        ax.plot([e for e, _, _ in w], [100 * s for _, _, s in w], marker="o", label=name)
    ax.set_xlabel("environment steps, all together")
    ax.set_ylabel(f"success per {WINDOW:,} steps (%)")
    ax.set_ylim(-5, 105)
    ax.legend()
    ax.set_title(f"PointMaze top-left, aligned prior, seed {d.name}")
    fig.tight_layout()
    fig.savefig(d / "learning.png", dpi=100)


if __name__ == "__main__":
    main()
