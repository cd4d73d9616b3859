"""The figure and table of docs/RESULTS.md's longer CarRacing runs, from the suite folders of
`apc experiment --suite suboptimal --methods ... --seeds 3 --steps 40000`. Writes
OUT/returns.png (each episode's return against steps, every run, with the driver's mean) and
prints per run: the mean of the last 5 episodes, the best episode, the episodes above the
driver, and (APC) the prior actor's share of the last 5 episodes' steps.
Usage: python suboptimal_long.py SUITE_FOLDER [SUITE_FOLDER ...] OUT_FOLDER"""
import csv, glob, os, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

DRIVER = 253  # mean return of the shipped driver's bag (bags/bags.yaml)
roots, out = sys.argv[1:-1], sys.argv[-1]
colors = {"apc": "tab:blue", "parrot": "tab:orange", "sac": "tab:gray", "il": "tab:green",
          "qfilter": "tab:red"}
fig, ax = plt.subplots(figsize=(7, 4))
print("| method | seed | last 5 episodes (mean) | best episode | episodes above the driver | prior actor's share, last 5 |")
print("|---|---|---|---|---|---|")
for d in sorted(d for root in roots for d in glob.glob(os.path.join(root, "*", "*-seed*"))):
    method = d.rsplit("-", 2)[-2]
    seed = d.rsplit("seed", 1)[-1]
    eps = list(csv.DictReader(open(os.path.join(d, "episodes.csv"))))
    steps = [int(e["end_step"]) for e in eps]
    rets = [float(e["return"]) for e in eps]
    ax.plot(steps, rets, color=colors.get(method, "k"), alpha=0.8, lw=1,
            ls=["-", "--", ":"][int(seed) % 3], label=method if seed == "0" else None)
    share = "-"
    if method == "apc":
        chosen = [[int(x) for x in e["chosen_per_actor"].split(";")] for e in eps[-5:]]
        share = f"{100 * sum(c[1] for c in chosen) / sum(sum(c) for c in chosen):.0f} %"
    above = sum(r > DRIVER for r in rets)
    print(f"| {method} | {seed} | {sum(rets[-5:]) / 5:.0f} | {max(rets):.0f} | {above} of {len(rets)} | {share} |")
ax.axhline(DRIVER, color="k", lw=0.8, ls="--", label=f"driver's mean ({DRIVER})")
ax.set_xlabel("environment steps")
ax.set_ylabel("episode return")
ax.set_title("CarRacing, the sub-optimal driver's prior, 3 seeds each (- / -- / : = seed 0 / 1 / 2)", fontsize=9)
ax.grid(alpha=0.3)
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(os.path.join(out, "returns.png"), dpi=100)
