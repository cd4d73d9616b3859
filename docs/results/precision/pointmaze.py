"""docs/PERFORMANCE.md's bf16 check on a harder task: plain SAC on PointMaze, the misaligned
suite's top-left goal (config/paper/pointmaze.yaml through `apc experiment --paper`: five MuJoCo
simulators over DDS, lock-step), f32 against bf16 products, from runs of
    apc experiment --suite misaligned --goals top_left --steps 300000 --paper --seeds 4 \
        --methods sac --precision P --dir DIR
Each argument is LABEL=EPISODES_CSV; the label's first word (f32 or bf16) picks the colour.
Writes OUT/pointmaze_success.png (success rate and mean return per 25,000 steps, every run) and
prints the same per run as a table. Usage: python pointmaze.py OUT LABEL=CSV [LABEL=CSV ...]"""
import csv, os, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

BIN = 25_000
UNTIL = 300_000  # the runs' budget; RESULTS.md's f32 run went on to 500,000
out, runs = sys.argv[1], [a.split("=", 1) for a in sys.argv[2:]]
colors = {"f32": "tab:gray", "bf16": "tab:blue"}
styles = ["-", "--", ":", "-.", (0, (5, 1)), (0, (1, 3))]
fig, (ax_s, ax_r) = plt.subplots(1, 2, figsize=(11, 4))
table = []
seen = {}
for label, path in runs:
    eps = list(csv.DictReader(open(path)))
    bins = {}
    for e in eps:
        if int(e["end_step"]) >= UNTIL:
            continue
        bins.setdefault(int(e["end_step"]) // BIN, []).append(e)
    xs = sorted(bins)
    success = [sum(int(e["success"]) for e in bins[b]) / len(bins[b]) for b in xs]
    ret = [sum(float(e["return"]) for e in bins[b]) / len(bins[b]) for b in xs]
    kind = label.split()[0]
    n = seen.get(kind, 0)
    seen[kind] = n + 1
    mid = [(b + 0.5) * BIN for b in xs]
    ax_s.plot(mid, success, color=colors.get(kind, "tab:red"), ls=styles[n % 4], marker="o", ms=3, label=label)
    ax_r.plot(mid, ret, color=colors.get(kind, "tab:red"), ls=styles[n % 4], marker="o", ms=3, label=label)
    table.append((label, xs, success, ret))
for ax, what in ((ax_s, "success rate"), (ax_r, "mean return")):
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"{what} per {BIN:,} steps")
    ax.grid(alpha=0.3)
ax_s.legend(fontsize=8)
fig.suptitle("PointMaze top-left (misaligned suite), plain SAC [512, 256], paper config: f32 against bf16 products",
             fontsize=10)
fig.tight_layout()
fig.savefig(os.path.join(out, "pointmaze_success.png"), dpi=100)
width = max(len(t[1]) for t in table)
print("| run | " + " | ".join(f"{b * BIN // 1000}-{(b + 1) * BIN // 1000}k" for b in range(width)) + " |")
print("|---|" + "---|" * width)
for label, xs, success, ret in table:
    cells = {b: f"{s:.2f} ({r:.0f})" for b, s, r in zip(xs, success, ret)}
    print(f"| {label} | " + " | ".join(cells.get(b, "-") for b in range(width)) + " |")
