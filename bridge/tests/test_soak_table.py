"""bench/soak.py, the soak's table, on health logs whose figures are known."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HEADER = (
    "elapsed_s,steps,update_rounds,commands,zero_commands,control_count,control_p50_us,"
    "control_p99_us,control_max_us,gap_max_ms,gaps_over_watchdog,watchdog_ms,rss_kb,heap_in_use_kb,"
    "heap_free_kb"
)


def health(path: Path, rows: list[tuple]) -> None:
    lines = [HEADER]
    for t, steps, rounds, p50, p99, mx, gap, over, rss in rows:
        lines.append(f"{t},{steps},{rounds},{steps},0,3000,{p50},{p99},{mx},{gap},{over},100,{rss},{rss // 2},0")
    path.write_text("\n".join(lines) + "\n")


def test_the_table_has_each_window_and_the_growth_after_the_replay_filled(tmp_path: Path) -> None:
    # local: the replay (1,000 steps) fills at minute 2; from there 100,000 kB, 101,500 kB (a
    # sawtooth's peak), 100,000 kB, 101,500 kB: the line through them rises 300 kB a minute from
    # 100,300 kB
    health(
        tmp_path / "local-health.csv",
        [
            (60.0, 500, 100, 200, 900, 3000, 21.0, 0, 90_000),
            (120.0, 1000, 250, 210, 1100, 5000, 22.0, 0, 100_000),
            (180.0, 1500, 400, 190, 950, 4000, 35.0, 2, 101_500),
            (240.0, 2000, 550, 205, 1000, 4500, 21.5, 0, 100_000),
            (300.0, 2500, 700, 205, 1000, 4500, 21.5, 0, 101_500),
        ],
    )
    (tmp_path / "rss.csv").write_text("elapsed_s,process,rss_kb\n60,learner,200000\n240,learner,200000\n")
    out = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "soak.py"), str(tmp_path), "--window-min", "2", "--buffer", "1000"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    lines = out.splitlines()
    windows = [line for line in lines if line.startswith("| local |")]
    assert len(windows) == 3, out
    # minutes 0-2: p50 the median of 200 and 210 us, p99 the larger row's, rounds 250 in 2 min
    assert windows[0].split("|")[4:8] == [" 0.20 ", " 1.10 ", " 5.00 ", " 0 "], out
    assert windows[0].split("|")[-2].strip() == "125", out
    # minutes 2-4: the two gaps over the watchdog, the longest gap 35 ms
    assert windows[1].split("|")[7:9] == [" 2 ", " 35.0 "], out
    growth = next(line for line in lines if line.startswith("| local (from minute 2)"))
    # 300 kB a minute from 100,300 kB: 17.95 % an hour (the end points alone would say 45 %)
    assert "+17.95 %" in growth, out
    # residuals -300, 900, -900, 300 kB: the slope's standard error 7.07 kB/s, 25.38 % an hour
    assert growth.split("|")[5] == " 25.38 % ", out
    # the line from 100,300 kB to 101,200 kB, in MB of 1,024 kB
    assert growth.split("|")[2:4] == [" 97.9 ", " 98.8 "], out
    # the learner has no health log; its /proc samples are there, but no node of its setup
    # (the fleet's robots) says when its replay filled
    assert any(line.startswith("| learner |") and "never filled" in line for line in lines), out
    assert (tmp_path / "soak.png").exists()


def test_the_learner_s_own_rows_give_its_allocator_s_account_per_window(tmp_path: Path) -> None:
    health(tmp_path / "r1-health.csv", [(60.0, 100, 50, 200, 900, 3000, 21.0, 0, 90_000)])
    (tmp_path / "learner-memory.csv").write_text(
        "elapsed_s,steps,update_rounds,snapshots,inbox_full,rss_kb,heap_in_use_kb,heap_free_kb\n"
        "60.0,1000,900,10,0,204800,102400,10240\n"
        "120.0,2000,1900,20,0,215040,102400,20480\n"
        "180.0,3000,2900,30,0,225280,103424,30720\n"
    )
    out = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "soak.py"), str(tmp_path), "--window-min", "2"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    rows = [line for line in out.splitlines() if line.startswith("| learner | ") and "MB" not in line]
    # minutes 0-2 end at the second row, 2-4 at the third: resident, in use, free, steps, rounds
    assert [r.split("|")[3:8] for r in rows] == [
        [" 210.0 ", " 100.0 ", " 20.0 ", " 2000 ", " 1900 "],
        [" 220.0 ", " 101.0 ", " 30.0 ", " 3000 ", " 2900 "],
    ], out
