"""The run-folder plots: PNG files that decode, from CSVs as `apc run` writes them."""

import subprocess
import sys

import pytest

from apc_bridge.plot import plot_run, running


def test_running_mean_uses_the_last_window():
    assert running([0, 1, 1, 1], window=2) == [0, 0.5, 1, 1]


def write_run(tmp_path):
    (tmp_path / "episodes.csv").write_text(
        "env,episode,end_step,length,return,success,chosen_per_actor\n"
        + "".join(f"/,{i},{(i + 1) * 50},50,{-50 + i},{int(i > 3)},25;25\n" for i in range(8))
    )
    rows = "".join(f"/,{e},{s},{(s // 10) % 2},0,0.5;0.5\n" for e in range(5) for s in range(50))
    (tmp_path / "selection.csv").write_text("env,episode,step,chosen,warmup,probabilities\n" + rows)


def test_plots_are_png_files(tmp_path):
    write_run(tmp_path)
    written = plot_run(tmp_path, ["prior_free", "top_left"])
    assert [p.name for p in written] == ["success.png", "return.png", "selection.png"]
    for p in written:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size > 5000


def test_cli_names_what_is_missing(tmp_path):
    out = subprocess.run([sys.executable, "-m", "apc_bridge", "plot", str(tmp_path)],
                         capture_output=True, text=True)
    assert out.returncode != 0
    assert "episodes.csv" in out.stderr
    with pytest.raises(SystemExit):
        plot_run(tmp_path)
