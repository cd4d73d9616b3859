"""The figure aligned_eta_share.png of docs/RESULTS.md from the run folders of three
`apc experiment --suite aligned` runs (paths below): per APC run, the share of steps the
arbitrator gave the prior's actor over the last 2,000 learning steps (selection.csv) against
the final success rate (last 20 episodes, episodes.csv). Usage: python aligned_eta_share.py OUT.png"""
import csv, glob, os, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
sets = [("runs/aligned_3seeds", "eta = 1", "tab:blue"), ("runs/aligned_eta0.1", "eta = 0.1", "tab:orange"), ("runs/aligned_eta0.01", "eta = 0.01", "tab:red")]
fig, ax = plt.subplots(figsize=(6, 4))
for root, label, color in sets:
    xs, ys = [], []
    for d in sorted(glob.glob(os.path.join(root, "*", "*-apc-seed*"))):
        rows = [r for r in csv.DictReader(open(os.path.join(d, "selection.csv"))) if r["warmup"] == "0"]
        last = [int(r["chosen"]) for r in rows][-2000:]
        ep = [int(e["success"]) for e in csv.DictReader(open(os.path.join(d, "episodes.csv")))]
        xs.append(sum(1 for c in last if c != 0) / len(last))
        ys.append(100 * sum(ep[-20:]) / len(ep[-20:]))
    ax.scatter(xs, ys, label=label, color=color, alpha=0.8)
ax.set_xlabel("share of the aligned prior's actor, last 2,000 steps")
ax.set_ylabel("final success (%)")
ax.set_title("APC, aligned prior, 8,000 steps, 9 runs per eta")
ax.set_xlim(-0.02, 0.62)
ax.legend()
ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(sys.argv[1], dpi=100)
