"""The figures and window table of docs/RESULTS.md's longer aligned runs, from the run folders
of `apc experiment --suite aligned --goals top_left --methods ... --seeds 3 --steps 40000`
(one or more suite folders). Writes OUT/success_curves.png (running success over the last 20
episodes against steps, every run), OUT/apc_windows.png (APC: the prior actor's share of the
decisions and the critics' mean gap Q_prior - Q_free, per 5,000 steps) and prints the
per-window table. Usage: python aligned_long.py RUNS_FOLDER [RUNS_FOLDER ...] OUT_FOLDER"""
import csv, glob, os, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

roots, out = sys.argv[1:-1], sys.argv[-1]
WINDOW = 5000
colors = {"apc": "tab:blue", "parrot": "tab:orange", "sac": "tab:gray", "il": "tab:green",
          "qfilter": "tab:red"}
fig, ax = plt.subplots(figsize=(7, 4))
for d in sorted(d for root in roots for d in glob.glob(os.path.join(root, "*", "*-seed*"))):
    method = d.rsplit("-", 2)[-2]
    eps = list(csv.DictReader(open(os.path.join(d, "episodes.csv"))))
    steps = [int(e["end_step"]) for e in eps]
    succ = [int(e["success"]) for e in eps]
    run = [100 * sum(succ[max(0, i - 19):i + 1]) / len(succ[max(0, i - 19):i + 1]) for i in range(len(succ))]
    seed = d.rsplit("seed", 1)[-1]
    ax.plot(steps, run, color=colors.get(method, "k"), alpha=0.8,
            label=method if seed == "0" else None, ls=["-", "--", ":"][int(seed) % 3])
ax.set_xlabel("environment steps")
ax.set_ylabel("success, last 20 episodes (%)")
ax.set_title("PointMaze top_left, aligned prior, 3 seeds each (- / -- / : = seed 0 / 1 / 2)", fontsize=9)
ax.set_ylim(-5, 105)
ax.grid(alpha=0.3)
ax.legend()
fig.tight_layout()
fig.savefig(os.path.join(out, "success_curves.png"), dpi=100)

print("| run | window (steps) | success | prior actor's share | mean Q_prior - Q_free |")
print("|---|---|---|---|---|")
fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
for d in sorted(d for root in roots for d in glob.glob(os.path.join(root, "*", "*-apc-seed*"))):
    seed = d.rsplit("seed", 1)[-1]
    eps = list(csv.DictReader(open(os.path.join(d, "episodes.csv"))))
    sel = list(csv.DictReader(open(os.path.join(d, "selection.csv"))))
    xs, shares, gaps = [], [], []
    for w in range(0, len(sel), WINDOW):
        rows = [r for r in sel[w:w + WINDOW] if r["warmup"] == "0"]
        ends = [e for e in eps if w < int(e["end_step"]) <= w + WINDOW]
        if not rows:
            continue
        share = sum(r["chosen"] != "0" for r in rows) / len(rows)
        q = [[float(v) for v in r["q_values"].split(";")] for r in rows]
        gap = sum(v[1] - v[0] for v in q) / len(q)
        s = sum(int(e["success"]) for e in ends) / max(1, len(ends))
        print(f"| apc seed {seed} | {w}-{w + WINDOW} | {100 * s:.0f} % of {len(ends)} | {100 * share:.0f} % | {gap:+.2f} |")
        xs.append(w + WINDOW)
        shares.append(100 * share)
        gaps.append(gap)
    ls = ["-", "--", ":"][int(seed) % 3]
    top.plot(xs, shares, "o" + ls, color="tab:blue", label=f"seed {seed}")
    bottom.plot(xs, gaps, "o" + ls, color="tab:purple", label=f"seed {seed}")
top.set_ylabel("prior actor's share (%)")
top.set_ylim(-5, 105)
top.grid(alpha=0.3)
top.legend(fontsize=8)
top.set_title("APC, top_left with its own prior: per 5,000 steps", fontsize=10)
bottom.axhline(0, color="k", lw=0.8)
bottom.set_ylabel("mean Q_prior - Q_free")
bottom.set_xlabel("environment steps (end of window)")
bottom.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(os.path.join(out, "apc_windows.png"), dpi=100)
