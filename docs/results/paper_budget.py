"""The figures of docs/RESULTS.md's paper-budget runs (`apc experiment --paper`), from their run
folders: OUT/success.png (running success rate over the last 50 episodes of all environments
against environment steps, one line per run, with the paper's reported figures marked),
OUT/return.png (the same for the mean return), OUT/apc_selection.png (APC runs: the prior
actor's share of the post-warm-up decisions per window, and the share of its reward-shared
latents outside the latent bound since the start, warm-up included, from episodes.csv). Prints a per-window table.
Usage: python paper_budget.py OUT_FOLDER TITLE "PAPER_MARKS" RUN_FOLDER [RUN_FOLDER ...]
PAPER_MARKS: semicolon-separated "plot:method:steps:value:label" with plot success or return,
e.g. "success:apc:500000:100:APC 100 % at ~0.5M"."""
import csv, os, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

out, title, marks, runs = sys.argv[1], sys.argv[2], sys.argv[3], [r.rstrip("/") for r in sys.argv[4:]]
WINDOW_EPISODES = 50
colors = {"apc": "tab:blue", "parrot": "tab:orange", "sac": "tab:gray", "il": "tab:green",
          "qfilter": "tab:red"}


def method_of(run):
    return os.path.basename(run.rstrip("/")).rsplit("-", 2)[-2]


def running(xs, n=WINDOW_EPISODES):
    return [sum(xs[max(0, i - n + 1):i + 1]) / len(xs[max(0, i - n + 1):i + 1]) for i in range(len(xs))]


episodes = {r: list(csv.DictReader(open(os.path.join(r, "episodes.csv")))) for r in runs}
for what, key, scale, ylabel in (("success", "success", 100, "success, last 50 episodes (%)"),
                                 ("return", "return", 1, "return, mean of last 50 episodes")):
    fig, ax = plt.subplots(figsize=(7.5, 4))
    for r, eps in episodes.items():
        eps = sorted(eps, key=lambda e: int(e["end_step"]))
        m = method_of(r)
        ax.plot([int(e["end_step"]) for e in eps], [scale * v for v in running([float(e[key]) for e in eps])],
                color=colors.get(m, "k"), label=f"{m} (here, {int(eps[-1]['end_step']) if eps else 0:,} steps)")
    last = max((int(e["end_step"]) for eps in episodes.values() for e in eps), default=0)
    right = max(520_000, 1.05 * last)
    for mark in filter(None, marks.split(";")):
        plot, m, steps, value, label = mark.split(":", 4)
        if plot == what:
            # A claim beyond the plotted range sits at its right edge (its label says where).
            ax.plot([min(float(steps), right)], [float(value)], marker="*", ms=14, color=colors.get(m, "k"),
                    ls="none", label=f"paper: {label}")
    ax.set_xlim(0, right)
    ax.set_xlabel("environment steps (all environments)")
    ax.set_ylabel(ylabel)
    if what == "success":
        ax.set_ylim(-5, 105)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(os.path.join(out, f"{what}.png"), dpi=100)
    plt.close(fig)

apc = [r for r in runs if method_of(r) == "apc"]
if apc:
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 5), sharex=True)
    print("| run | steps | decisions after warm-up | prior actor's share | shared latents out of bound |")
    print("|---|---|---|---|---|")
    for r in apc:
        window = 25_000
        counts = {}
        with open(os.path.join(r, "selection.csv")) as f:
            for i, row in enumerate(csv.DictReader(f)):
                if row["warmup"] != "0":
                    continue
                c = counts.setdefault(i // window, [0, 0])
                c[0] += 1
                c[1] += row["chosen"] != "0"
        xs = [(w + 1) * window for w in sorted(counts)]
        shares = [100 * counts[w][1] / counts[w][0] for w in sorted(counts)]
        top.plot(xs, shares, "o-", color="tab:blue", label=os.path.basename(r.rstrip('/')))
        eps = [e for e in episodes[r] if e.get("latents_out_of_bound")]
        steps = [int(e["end_step"]) for e in eps]
        oob = [100 * float(e["latents_out_of_bound"].split(";")[-1]) for e in eps]
        bottom.plot(steps, oob, color="tab:purple")
        for w, x, s in zip(sorted(counts), xs, shares):
            near = [o for st, o in zip(steps, oob) if x - window < st <= x]
            print(f"| {os.path.basename(r.rstrip('/'))} | {x - window:,}-{x:,} | {counts[w][0]:,} | {s:.0f} % | "
                  f"{(sum(near) / len(near)) if near else float('nan'):.0f} % |")
    top.set_ylabel("prior actor's share of\ndecisions (%), per 25k")
    top.set_ylim(-5, 105)
    top.grid(alpha=0.3)
    top.set_title("APC: the arbitrator's choice and reward sharing's latents", fontsize=9)
    bottom.set_ylabel("prior actor's shared latents\noutside the bound (%, cumulative)")
    bottom.set_ylim(-5, 105)
    bottom.set_xlabel("environment steps (decisions, all environments)")
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "apc_selection.png"), dpi=100)
    plt.close(fig)
