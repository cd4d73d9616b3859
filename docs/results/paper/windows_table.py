"""A run's windows.csv as a markdown table, its windows merged into blocks of BLOCK steps:
per block, each actor's share of the decisions, the mean Q gap between the best two actors, and
for each prior actor the share of its reward-shared latents outside the bound, their mean |z|
and its share of clamped actions; each actor's mean log pi. docs/RESULTS.md's (i) tables.

    python docs/results/paper/windows_table.py RUN_DIR [BLOCK]    # BLOCK default 50000
"""

import csv
import math
import pathlib
import sys


def mean(values):
    values = [v for v in values if not math.isnan(v)]
    return sum(values) / len(values) if values else math.nan


def split(row, column):
    return [float(v) for v in row[column].split(";")]


def main(run: pathlib.Path, block: int) -> None:
    with (run / "windows.csv").open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{run / 'windows.csv'}: no windows")
    n = len(split(rows[0], "chosen_share"))
    blocks: dict[int, list[dict]] = {}
    for r in rows:
        blocks.setdefault((int(r["end_step"]) - 1) // block, []).append(r)
    head = ["steps", "warm-up"] + [f"actor {i} chosen" for i in range(n)] + ["Q gap"]
    head += [f"actor {i} {what}" for i in range(1, n) for what in ("out of bound", "mean abs z", "clamped")]
    head += [f"actor {i} log pi" for i in range(n)]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    fmt = lambda x, pct=False: "-" if math.isnan(x) else (f"{100 * x:.0f} %" if pct else f"{x:.2f}")
    for b in sorted(blocks):
        rs = blocks[b]
        cells = [f"{b * block // 1000}-{(b + 1) * block // 1000}k", fmt(mean([float(r["warmup_share"]) for r in rs]), True)]
        cells += [fmt(mean([split(r, "chosen_share")[i] for r in rs]), True) for i in range(n)]
        cells.append(fmt(mean([float(r["q_gap"]) for r in rs])))
        for i in range(1, n):
            cells.append(fmt(mean([split(r, "shared_out_of_bound")[i] for r in rs]), True))
            cells.append(fmt(mean([split(r, "shared_abs_z")[i] for r in rs])))
            cells.append(fmt(mean([split(r, "clamped_share")[i] for r in rs]), True))
        cells += [fmt(mean([split(r, "mean_log_pi")[i] for r in rs])) for i in range(n)]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(pathlib.Path(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 50_000)
