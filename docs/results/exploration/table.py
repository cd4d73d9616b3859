"""The exploration table of docs/RESULTS.md ("What each prior explores") from the runs of
run.sh: for every (prior, goal) run and every random-actor run, the mean exp(-d) per step (d the
distance to the goal: the bridge's reward + 1), the share of steps in the goal's quadrant of
the maze and the closest approach to the goal (min d), over all five environments' trajectory
CSVs; a markdown table on stdout.

    python docs/results/exploration/table.py runs/exploration > docs/results/exploration/table.md
    python docs/results/exploration/table.py runs/exploration --plot docs/results/exploration/visits.png

With --plot, also where each run's steps went: a 2-D histogram of the positions per run.
"""

import csv
import math
import pathlib
import sys

GOALS = ["top_left", "top_right", "bottom_left", "bottom_right"]
# The quadrant of each goal: signs of (x, y) in the maze frame (centre at 0, y up).
QUADRANT = {"top_left": (-1, 1), "top_right": (1, 1), "bottom_left": (-1, -1), "bottom_right": (1, -1)}


def measure(run: pathlib.Path, goal: str) -> dict | None:
    files = sorted(run.glob("trajectory.csv*"))
    steps = closeness = inside = 0
    nearest = math.inf
    sx, sy = QUADRANT[goal]
    for f in files:
        with f.open() as fh:
            for row in csv.DictReader(fh):
                x, y = (float(v) for v in row["observation"].split(";")[:2])
                steps += 1
                near = float(row["reward"]) + 1.0  # exp(-d)
                closeness += near
                nearest = min(nearest, -math.log(near) if near > 0 else math.inf)
                inside += (x * sx > 0) and (y * sy > 0)
    if steps == 0:
        return None
    successes = 0
    episodes = run / "episodes.csv"
    if episodes.exists():
        with episodes.open() as fh:
            successes = sum(int(r["success"]) for r in csv.DictReader(fh))
    return {"steps": steps, "closeness": closeness / steps, "quadrant": inside / steps,
            "nearest": nearest, "successes": successes}


def main(folder: pathlib.Path) -> None:
    cells = {}
    for goal in GOALS:
        cells[("random", goal)] = measure(folder / f"random-{goal}", goal)
        for prior in GOALS:
            if prior != goal:
                cells[(prior, goal)] = measure(folder / f"{prior}-on-{goal}", goal)
    print("| actor (warm-up) | " + " | ".join(f"goal {g}" for g in GOALS) + " |")
    print("|---|" + "---|" * len(GOALS))
    for actor in ["random"] + GOALS:
        row = []
        for goal in GOALS:
            m = cells.get((actor, goal))
            if actor == goal:
                row.append("(its own goal)")
            elif m is None:
                row.append("not run")
            else:
                base = cells.get(("random", goal))
                ratio = f", {m['closeness'] / base['closeness']:.2f}x random" if base and actor != "random" else ""
                row.append(f"{m['closeness']:.4f}{ratio}; {100 * m['quadrant']:.1f} %; "
                           f"{m['nearest']:.2f} m; {m['successes']}")
        name = "uniform random" if actor == "random" else f"prior {actor}"
        print(f"| {name} | " + " | ".join(row) + " |")
    steps = {m["steps"] for m in cells.values() if m}
    print(f"\nEach cell: mean exp(-d) per step (and its ratio to the random actor's on that goal); the "
          f"share of steps in the goal's quadrant; the closest approach to the goal; the episodes "
          f"that reached it (d < 0.5). Steps per cell: {', '.join(str(s) for s in sorted(steps))}.")


def positions(run: pathlib.Path):
    xs, ys = [], []
    for f in sorted(run.glob("trajectory.csv*")):
        with f.open() as fh:
            for row in csv.DictReader(fh):
                x, y = (float(v) for v in row["observation"].split(";")[:2])
                xs.append(x)
                ys.append(y)
    return xs, ys


def plot(folder: pathlib.Path, out: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = sorted(d for d in folder.iterdir() if any(d.glob("trajectory.csv*")))
    cols = 4
    rows = (len(runs) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 3 * rows), squeeze=False)
    goal_xy = {g: (sx * 4, sy * 4) for g, (sx, sy) in QUADRANT.items()}
    for ax, run in zip(axes.flat, runs):
        xs, ys = positions(run)
        ax.hist2d(xs, ys, bins=44, range=[[-5.5, 5.5], [-5.5, 5.5]], cmap="magma", cmin=1)
        goal = run.name.split("-")[-1].replace("on-", "")
        gx, gy = goal_xy.get(goal, (None, None))
        if gx is not None:
            ax.plot([gx], [gy], marker="*", color="tab:green", markersize=14)
        ax.set_title(run.name, fontsize=9)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in list(axes.flat)[len(runs):]:
        ax.axis("off")
    fig.suptitle("where 50,000 warm-up steps went (star: the goal)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=90)


if __name__ == "__main__":
    args = sys.argv[1:]
    folder = pathlib.Path(args[0] if args and not args[0].startswith("--") else "runs/exploration")
    if "--plot" in args:
        plot(folder, pathlib.Path(args[args.index("--plot") + 1]))
    else:
        main(folder)
