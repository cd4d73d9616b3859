"""The soak's table and figure (bench/soak.sh): per process and 10 minutes, resident memory, the
control tick's p50 / p99 / max, command gaps beyond the watchdog and update rounds per minute;
then each process's memory growth over the part of the run after its replay memory was full
(the least-squares line through its samples there).

    python bench/soak.py OUT [--window-min 10] [--buffer N]

A window's p50 is the median of its rows' p50s, its p99 the largest row p99 (an upper bound of
the window's own), its max the largest row max.
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path


def read(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def num(x: str) -> float | None:
    return float(x) if x not in ("", None) else None


def replay_full(out: Path, nodes: list[str], buffer: int) -> dict[str, float]:
    """When each setup's replay memory filled: the local node's own steps; the fleet's learner
    stores both robots' steps (their rows, a minute apart each, added row by row)."""
    full: dict[str, float] = {}
    logs = {n: read(out / f"{n}-health.csv") for n in nodes}
    for r in logs.get("local", []):
        if float(r["steps"]) >= buffer:
            full["local"] = float(r["elapsed_s"])
            break
    for a, b in zip(logs.get("r1", []), logs.get("r2", [])):
        if float(a["steps"]) + float(b["steps"]) >= buffer:
            full["fleet"] = max(float(a["elapsed_s"]), float(b["elapsed_s"]))
            break
    return full


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--window-min", type=float, default=10.0)
    ap.add_argument("--buffer", type=int, default=50_000, help="replay capacity (bench/soak.sh's BUFFER)")
    args = ap.parse_args()
    w = args.window_min * 60.0
    nodes = sorted(p.name[: -len("-health.csv")] for p in args.out.glob("*-health.csv"))
    rss_rows = read(args.out / "rss.csv") if (args.out / "rss.csv").exists() else []
    print(f"| process | minutes | RSS MB (end) | tick p50 ms | tick p99 ms | tick max ms | "
          f"gaps > watchdog | longest gap ms | steps | update rounds / min |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    series: dict[str, list[tuple[float, float]]] = {}
    for name in nodes:
        rows = read(args.out / f"{name}-health.csv")
        prev_rounds, prev_t = 0.0, 0.0
        k = 0
        while True:
            lo, hi = k * w, (k + 1) * w
            win = [r for r in rows if lo < float(r["elapsed_s"]) <= hi + 1.0]
            if not win:
                break
            p50 = [num(r["control_p50_us"]) for r in win if num(r["control_p50_us"]) is not None]
            p99 = [num(r["control_p99_us"]) for r in win if num(r["control_p99_us"]) is not None]
            mx = [num(r["control_max_us"]) for r in win if num(r["control_max_us"]) is not None]
            gaps = [num(r["gap_max_ms"]) for r in win if num(r["gap_max_ms"]) is not None]
            over = sum(int(r["gaps_over_watchdog"]) for r in win)
            last = win[-1]
            t, rounds = float(last["elapsed_s"]), float(last["update_rounds"])
            per_min = (rounds - prev_rounds) / max(t - prev_t, 1e-9) * 60.0
            prev_rounds, prev_t = rounds, t
            rss = num(last["rss_kb"])

            def ms(v: list[float], f) -> str:
                return f"{f(v) / 1e3:.2f}" if v else "-"

            print(f"| {name} | {lo / 60:.0f}-{t / 60:.0f} | {rss / 1024 if rss else float('nan'):.1f} | "
                  f"{ms(p50, statistics.median)} | {ms(p99, max)} | {ms(mx, max)} | {over} | "
                  f"{max(gaps) if gaps else 0:.1f} | {int(float(last['steps']))} | {per_min:.0f} |")
            k += 1
        series[name] = [(float(r["elapsed_s"]), num(r["rss_kb"]) or 0.0) for r in rows]
    # processes without a health log (the learner, the bridges): /proc samples
    for r in rss_rows:
        if r["process"] not in nodes:
            series.setdefault(r["process"], []).append((float(r["elapsed_s"]), float(r["rss_kb"])))
    # the learner's own rows (apc learn --health-csv): its allocator's account per window
    learner = args.out / "learner-memory.csv"
    if learner.exists():
        rows = read(learner)
        print()
        print("| learner | minutes | RSS MB | heap in use MB | heap free MB | steps | update rounds |")
        print("|---|---|---|---|---|---|---|")
        k = 0
        while True:
            win = [r for r in rows if k * w < float(r["elapsed_s"]) <= (k + 1) * w + 1.0]
            if not win:
                break
            last = win[-1]

            def mb(key: str) -> str:
                v = num(last[key])
                return f"{v / 1024:.1f}" if v is not None else "-"

            print(f"| learner | {k * w / 60:.0f}-{float(last['elapsed_s']) / 60:.0f} | {mb('rss_kb')} | "
                  f"{mb('heap_in_use_kb')} | {mb('heap_free_kb')} | {last['steps']} | {last['update_rounds']} |")
            k += 1
    print()
    # The growth is the least-squares line through every sample of the part (a sample alone
    # swings with the allocator's sawtooth: a robot assembles a snapshot twice a second).
    print("| process | RSS MB at the start of the measured part (the line's) | at the end | growth per hour | its standard error |")
    print("|---|---|---|---|---|")
    full = replay_full(args.out, nodes, args.buffer)
    for name, pts in sorted(series.items()):
        # the part after its setup's replay memory filled
        start = full.get("local" if name.startswith("local") else "fleet")
        if start is None:
            print(f"| {name} | - | - | not measured: the replay memory never filled | - |")
            continue
        part = [(t, m) for t, m in pts if t >= start]
        if len(part) < 2:
            print(f"| {name} | - | - | not measured (ran {pts[-1][0] / 60 if pts else 0:.0f} min) | - |")
            continue
        t0, t1 = part[0][0], part[-1][0]
        ts, ms = [t for t, _ in part], [m for _, m in part]
        slope, intercept = statistics.linear_regression(ts, ms)
        m0, m1 = intercept + slope * t0, intercept + slope * t1
        growth = slope * 3600.0 / m0 * 100.0
        # the slope's standard error: the residuals' variance over the times' sum of squares
        residual = sum((m - intercept - slope * t) ** 2 for t, m in part)
        spread = statistics.pvariance(ts) * len(ts)
        se = (residual / (len(part) - 2) / spread) ** 0.5 if len(part) > 2 else float("nan")
        print(f"| {name} (from minute {t0 / 60:.0f}) | {m0 / 1024:.1f} | {m1 / 1024:.1f} | {growth:+.2f} % "
              f"| {se * 3600.0 / m0 * 100.0:.2f} % |")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name, pts in sorted(series.items()):
        a.plot([t / 60 for t, _ in pts], [m / 1024 for _, m in pts], label=name)
    a.set_ylabel("resident MB")
    a.legend(fontsize=7)
    for name in nodes:
        rows = read(args.out / f"{name}-health.csv")
        pts = [(float(r["elapsed_s"]) / 60, num(r["control_p99_us"])) for r in rows]
        pts = [(t, v / 1e3) for t, v in pts if v is not None]
        b.plot([t for t, _ in pts], [v for _, v in pts], label=f"{name} tick p99")
    b.set_ylabel("ms per minute's p99")
    b.set_xlabel("minutes")
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out / "soak.png", dpi=120)


if __name__ == "__main__":
    main()
