"""The paced lock-step comparison over seeds: for each seed's folder of
docs/results/fleet/learning.sh, the last 50 episodes' success of the node and of the two robots,
their difference, and the mean over seeds per window of 4,000 steps, printed and drawn into
OUT (a PNG).

    .venv/bin/python docs/results/fleet/seeds.py OUT.png DIR [DIR ...]
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from learning import WINDOW, episodes, windows  # noqa: E402


def last50(eps):
    last = sorted(eps)[-50:]
    return 100 * sum(s for _, s in last) / max(1, len(last))


def main() -> None:
    out, dirs = Path(sys.argv[1]), [Path(d) for d in sys.argv[2:]]
    rows, curves = [], []
    for d in dirs:
        local = episodes(d / "local-episodes.csv", 1)
        remote = episodes(d / "r1-episodes.csv", 2) + episodes(d / "r2-episodes.csv", 2)
        total = max(step for step, _ in local + remote)
        rows.append((d.name, last50(local), last50(remote)))
        curves.append((windows(local, total), windows(remote, total)))
    print("| seed folder | one node: last 50 | 2 robots: last 50 | robots - node |")
    print("|---|---|---|---|")
    for name, ln, rn in rows:
        print(f"| {name} | {ln:.0f} % | {rn:.0f} % | {rn - ln:+.0f} |")
    n = len(rows)
    diffs = [r - l for _, l, r in rows]
    mean = sum(diffs) / n
    sd = (sum((x - mean) ** 2 for x in diffs) / max(1, n - 1)) ** 0.5
    ml, mr = sum(l for _, l, _ in rows) / n, sum(r for _, _, r in rows) / n
    print(f"| mean of {n} | {ml:.1f} % | {mr:.1f} % | {mean:+.1f} (sd {sd:.1f}) |")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for i, (label, color) in enumerate([("one node, 2 environments", "C0"), ("2 robots, one learner", "C1")]):
        ends = [e for e, _, _ in curves[0][i]]
        for c in curves:
            ax.plot(ends, [100 * s for _, _, s in c[i]], color=color, alpha=0.25, lw=1)
        means = [100 * sum(c[i][k][2] for c in curves) / n for k in range(len(ends))]
        ax.plot(ends, means, color=color, marker="o", lw=2, label=f"{label} (mean of {n} seeds)")
    ax.set_xlabel("environment steps, all together")
    ax.set_ylabel(f"success per {WINDOW:,} steps (%)")
    ax.set_ylim(-5, 105)
    ax.legend(fontsize=8)
    ax.set_title("PointMaze top-left, aligned prior, paced lock-step (thin: each seed)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)


if __name__ == "__main__":
    main()
