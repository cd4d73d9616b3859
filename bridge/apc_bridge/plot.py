"""`python -m apc_bridge plot RUN_DIR`: the PNG plots of a training run folder.

Reads RUN_DIR/episodes.csv (one row per episode, as `apc run --episodes-csv` writes it) and
RUN_DIR/selection.csv (one row per decision, `apc run --selection-csv`), and writes:
- success.png: running success rate (last 20 episodes) over environment steps;
- return.png: episode return over environment steps, with its running mean;
- selection.png: which actor the selector chose at each step of the last few episodes (the
  paper's Fig. 6), one row per episode;
- values.png (when selection.csv has the `q_values` column): each actor's Q estimate at the
  arbitrator's decisions and the selector's probability for it, averaged over blocks of
  decisions after the warm-up: whether the critics have separated, and how far the choice
  follows them; with episodes.csv's `latents_out_of_bound` column, a third panel: each prior
  actor's share of reward-shared latents T~(a; s) outside its latent bound;
- windows.png (from RUN_DIR/windows.csv, one row per window of 5,000 decisions): per actor and
  window the share chosen, the mean Q at the decisions with the gap between the best two, the
  reward-shared latents outside the bound and their mean |z|, the share of its actions clamped
  to the action bounds, and its mean log pi.
"""

import csv
import pathlib
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def _read(path: pathlib.Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open() as f:
        return list(csv.DictReader(f))


def running(values: list[float], window: int = 20) -> list[float]:
    out = []
    for i in range(len(values)):
        chunk = values[max(0, i + 1 - window): i + 1]
        out.append(sum(chunk) / len(chunk))
    return out


def value_curves(decisions: list[dict], block: int = 200):
    """Block means of the decisions after the warm-up: `(x, q, p)` with x the index (in all
    decisions) of each block's last decision, and q[i] / p[i] actor i's mean Q estimate and
    selection probability per block. Empty when no row has Q values."""
    rows = [(i, r) for i, r in enumerate(decisions) if r.get("warmup") == "0" and r.get("q_values")]
    x, q, p = [], [], []
    for start in range(0, len(rows), block):
        chunk = rows[start:start + block]
        qs = [[float(v) for v in r["q_values"].split(";")] for _, r in chunk]
        ps = [[float(v) for v in r["probabilities"].split(";")] for _, r in chunk]
        n = len(qs[0])
        if not q:
            q, p = [[] for _ in range(n)], [[] for _ in range(n)]
        x.append(chunk[-1][0])
        for i in range(n):
            q[i].append(sum(v[i] for v in qs) / len(qs))
            p[i].append(sum(v[i] for v in ps) / len(ps))
    return x, q, p


def out_of_bound_curves(episodes: list[dict]):
    """(end steps, per-actor series) of episodes.csv's `latents_out_of_bound` column: each
    actor's share of reward-shared latents outside its bound when the episode ended (NaN before
    its first). ([], []) when the column is absent (older runs)."""
    rows = [r for r in episodes if r.get("latents_out_of_bound")]
    if not rows:
        return [], []
    series = [[float(v) for v in r["latents_out_of_bound"].split(";")] for r in rows]
    width = max(len(s) for s in series)
    steps = [int(r["end_step"]) for r in rows]
    return steps, [[s[i] if i < len(s) else float("nan") for s in series] for i in range(width)]


def window_series(windows: list[dict], column: str) -> list[list[float]]:
    """Per actor, the values of a `;`-separated column of windows.csv, one per window."""
    rows = [[float(v) for v in r[column].split(";")] for r in windows]
    width = max((len(r) for r in rows), default=0)
    return [[r[i] if i < len(r) else float("nan") for r in rows] for i in range(width)]


def plot_windows(run: pathlib.Path, windows: list[dict], actor_names: list[str]) -> pathlib.Path:
    """windows.png: the arbitrator explained per window of decisions (module doc)."""
    x = [int(r["end_step"]) for r in windows]
    panels = [
        ("chosen_share", "chosen (%)", 100),
        ("mean_q", "mean Q at decisions", 1),
        ("shared_out_of_bound", "shared latents out\nof bound (%)", 100),
        ("shared_abs_z", "shared latents'\nmean |z|", 1),
        ("clamped_share", "own actions\nclamped (%)", 100),
        ("mean_log_pi", "mean log pi", 1),
    ]
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 1.8 * len(panels)), sharex=True)
    for ax, (column, label, scale) in zip(axes, panels):
        for i, series in enumerate(window_series(windows, column)):
            if any(v == v for v in series):  # not all NaN
                name = actor_names[i] if i < len(actor_names) else f"actor {i}"
                ax.plot(x, [scale * v for v in series], color=f"C{i}", label=name)
        if column == "mean_q":
            gap = [float(r["q_gap"]) for r in windows]
            twin = ax.twinx()
            twin.plot(x, gap, color="black", linestyle=":", label="gap (best - second)")
            twin.set_ylabel("Q gap", fontsize=8)
            twin.legend(fontsize=7, loc="lower left")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[0].set_title(f"{run.name}\nthe arbitrator per window of {windows[0]['decisions']} decisions",
                      fontsize=8)
    axes[-1].set_xlabel("environment steps (all envs)")
    fig.tight_layout()
    fig.savefig(run / "windows.png", dpi=110)
    plt.close(fig)
    return run / "windows.png"


def plot_run(run: pathlib.Path, actor_names: list[str] | None = None, last: int = 3) -> list[pathlib.Path]:
    episodes = _read(run / "episodes.csv")
    if not episodes:
        raise SystemExit(f"{run / 'episodes.csv'}: no episodes to plot")
    steps = [int(r["end_step"]) for r in episodes]
    returns = [float(r["return"]) for r in episodes]
    success = [float(r["success"]) for r in episodes]
    written = []

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(steps, [100 * s for s in running(success)], color="tab:green")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success rate, last 20 episodes (%)")
    ax.set_ylim(-5, 105)
    ax.grid(alpha=0.3)
    ax.set_title(f"{run.name}: success")
    fig.tight_layout()
    fig.savefig(run / "success.png", dpi=110)
    plt.close(fig)
    written.append(run / "success.png")

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(steps, returns, ".", alpha=0.4, label="episode")
    ax.plot(steps, running(returns), color="tab:red", label="mean of last 20")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("return")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"{run.name}: return")
    fig.tight_layout()
    fig.savefig(run / "return.png", dpi=110)
    plt.close(fig)
    written.append(run / "return.png")

    decisions = _read(run / "selection.csv")
    by_episode: dict[tuple, list[int]] = {}
    for r in decisions:
        by_episode.setdefault((r["env"], int(r["episode"])), []).append(int(r["chosen"]))
    keys = sorted(by_episode, key=lambda k: k[1])
    if len(keys) > last:
        keys = keys[:-1]  # the episode still running when training stopped is incomplete
    keys = keys[-last:]
    fig, axes = plt.subplots(max(1, len(keys)), 1, figsize=(7, 1.2 + 0.9 * max(1, len(keys))),
                             squeeze=False)
    n_actors = 1 + max((c for k in keys for c in by_episode[k]), default=0)
    if actor_names is None or len(actor_names) < n_actors:
        actor_names = [f"actor {i}" for i in range(n_actors)]
    for ax, key in zip(axes[:, 0], keys):
        chosen = by_episode[key]
        ax.scatter(range(len(chosen)), chosen, c=chosen, cmap="tab10", vmin=0, vmax=9, s=6)
        ax.set_yticks(range(n_actors))
        ax.set_yticklabels(actor_names[:n_actors])
        ax.set_ylim(-0.5, n_actors - 0.5)
        ax.set_ylabel(f"ep {key[1]}", rotation=0, ha="right")
    axes[-1, 0].set_xlabel("step in episode")
    axes[0, 0].set_title(f"actor chosen per step, last {len(keys)} complete episodes", fontsize=10)
    fig.tight_layout()
    fig.savefig(run / "selection.png", dpi=110)
    plt.close(fig)
    written.append(run / "selection.png")

    x, q, p = value_curves(decisions)
    oob_steps, oob = out_of_bound_curves(episodes)
    if x:
        rows = 3 if oob else 2
        fig, axes = plt.subplots(rows, 1, figsize=(7, 2.5 * rows), sharex=True)
        top, bottom = axes[0], axes[1]
        for i, (qi, pi) in enumerate(zip(q, p)):
            label = actor_names[i] if i < len(actor_names) else f"actor {i}"
            top.plot(x, qi, color=f"C{i}", label=label)
            bottom.plot(x, [100 * v for v in pi], color=f"C{i}", label=label)
        top.set_ylabel("Q estimate (block mean)")
        top.grid(alpha=0.3)
        top.legend(fontsize=8)
        top.set_title(f"{run.name}: the arbitrator's inputs and choice", fontsize=10)
        bottom.set_ylabel("selection probability (%)")
        bottom.set_ylim(-5, 105)
        bottom.grid(alpha=0.3)
        if oob:
            for i, series in enumerate(oob):
                if any(v == v for v in series):  # not all NaN
                    label = actor_names[i] if i < len(actor_names) else f"actor {i}"
                    axes[2].plot(oob_steps, [100 * v for v in series], color=f"C{i}", label=label)
            axes[2].set_ylabel("shared latents out\nof bound (%)")
            axes[2].set_ylim(-5, 105)
            axes[2].grid(alpha=0.3)
        axes[-1].set_xlabel("decisions (environment steps, all envs)")
        fig.tight_layout()
        fig.savefig(run / "values.png", dpi=110)
        plt.close(fig)
        written.append(run / "values.png")
    windows = _read(run / "windows.csv")
    if windows:
        n = len(window_series(windows, "chosen_share"))
        names = actor_names if actor_names and len(actor_names) >= n else [f"actor {i}" for i in range(n)]
        written.append(plot_windows(run, windows, names))
    return written


def prior_samples(rows: list[dict]) -> dict[int, dict[str, list[tuple[float, float]]]]:
    """samples.csv rows -> {state: {"demonstration": [(a0, a1)], "prior": [(a0, a1)]}}: the first
    two action dimensions of each kind, per state shown."""
    out: dict[int, dict[str, list[tuple[float, float]]]] = {}
    for r in rows:
        a1 = float(r["a1"]) if "a1" in r else 0.0
        out.setdefault(int(r["state"]), {"demonstration": [], "prior": []})[r["kind"]].append(
            (float(r["a0"]), a1))
    return out


def plot_prior(prior: pathlib.Path) -> pathlib.Path:
    """samples.png: per state, the prior's samples over the nearby demonstrations (Fig. 4a)."""
    rows = _read(prior / "samples.csv")
    if not rows:
        raise SystemExit(f"{prior / 'samples.csv'}: no samples to plot")
    by_state = prior_samples(rows)
    n = len(by_state)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.4), squeeze=False)
    for ax, (k, kinds) in zip(axes[0], sorted(by_state.items())):
        for kind, color, size in (("prior", "tab:blue", 4), ("demonstration", "black", 6)):
            pts = kinds[kind]
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=size, alpha=0.35 if kind == "prior" else 0.6,
                       color=color, label=f"{kind} ({len(pts)})")
        ax.set_xlim(-1.6, 1.6)
        ax.set_ylim(-1.6, 1.6)
        ax.set_aspect("equal")
        ax.set_title(f"state {k}", fontsize=9)
        ax.set_xlabel("action 0")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("action 1")
    axes[0, 0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"{prior.name}: prior samples T(z; s) beside the demonstrations near s", fontsize=10)
    fig.tight_layout()
    out = prior / "samples.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_suite(folder: pathlib.Path) -> list[pathlib.Path]:
    """Bar charts of an experiment folder's results.csv: final success and final return per
    method, one group per condition, mean over seeds with the seeds as dots."""
    rows = _read(folder / "results.csv")
    if not rows:
        raise SystemExit(f"{folder / 'results.csv'}: no results to plot")
    conditions = list(dict.fromkeys(r["condition"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    written = []
    for column, label, name in [("final_success_rate", "final success rate", "success_bars.png"),
                                ("final_return", "final return", "return_bars.png")]:
        fig, ax = plt.subplots(figsize=(max(6, 1.6 * len(conditions) * len(methods) / 3), 3.8))
        width = 0.8 / len(methods)
        for j, m in enumerate(methods):
            for i, c in enumerate(conditions):
                vals = [float(r[column]) for r in rows if r["condition"] == c and r["method"] == m
                        and r[column] not in ("", "nan")]
                if not vals:
                    continue
                x = i + (j - (len(methods) - 1) / 2) * width
                ax.bar(x, sum(vals) / len(vals), width, color=f"C{j}", label=m if i == 0 else None)
                ax.plot([x] * len(vals), vals, "k.", ms=3)
        ax.set_xticks(range(len(conditions)))
        ax.set_xticklabels([textwrap.fill(c, 26) for c in conditions], fontsize=8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=8)
        ax.set_title(f"{folder.name}: {label}", fontsize=10)
        fig.tight_layout()
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)
        written.append(folder / name)
    return written
