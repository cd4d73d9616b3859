"""docs/PERFORMANCE.md's bf16 learning check: plain SAC on the built-in point-mass task at the
paper's sizes ([512, 256], batch 256), the same seeds with `sac.precision: f32` and `bf16`, from
the run folders of
    apc sim --config CONFIG --method sac --steps 10000 --seed S --out DIR/<precision>-s<S>
(CONFIG: config/pointmaze.yaml, and a copy with `precision: bf16` under `sac:`). Writes
OUT/return_curves.png (the return's running mean over 10 episodes against steps, every run) and
prints the per-run table (mean return of the last 20 episodes, and of all episodes after the
warm-up). Usage: python precision.py DIR OUT"""
import csv, os, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

root, out = sys.argv[1], sys.argv[2]
colors = {"f32": "tab:gray", "bf16": "tab:blue"}
fig, ax = plt.subplots(figsize=(7, 4))
print("| run | seed | episodes | mean return, last 20 episodes | mean return after step 1000 |")
print("|---|---|---|---|---|")
for seed in range(3):
    for precision in ("f32", "bf16"):
        path = os.path.join(root, f"{precision}-s{seed}", "episodes.csv")
        if not os.path.exists(path):
            continue
        eps = list(csv.DictReader(open(path)))
        steps = [int(e["end_step"]) for e in eps]
        ret = [float(e["return"]) for e in eps]
        run = [sum(ret[max(0, i - 9):i + 1]) / len(ret[max(0, i - 9):i + 1]) for i in range(len(ret))]
        ax.plot(steps, run, color=colors[precision], alpha=0.85, ls=["-", "--", ":"][seed],
                label=precision if seed == 0 else None)
        late = [r for s, r in zip(steps, ret) if s > 1000]
        print(f"| {precision} | {seed} | {len(ret)} | {sum(ret[-20:]) / len(ret[-20:]):.1f} | "
              f"{sum(late) / max(1, len(late)):.1f} |")
ax.set_xlabel("environment steps")
ax.set_ylabel("return, running mean of 10 episodes")
ax.set_title("point mass, plain SAC [512, 256]: f32 against bf16 products (- / -- / : = seed 0 / 1 / 2)",
             fontsize=9)
ax.grid(alpha=0.3)
ax.legend()
fig.tight_layout()
fig.savefig(os.path.join(out, "return_curves.png"), dpi=100)
