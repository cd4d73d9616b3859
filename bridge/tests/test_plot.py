"""The run-folder plots: PNG files that decode, from CSVs as `apc run` writes them."""

import subprocess
import sys

import pytest

from apc_bridge.plot import out_of_bound_curves, plot_run, running, value_curves


def test_running_mean_uses_the_last_window():
    assert running([0, 1, 1, 1], window=2) == [0, 0.5, 1, 1]


def write_run(tmp_path, with_q=False):
    (tmp_path / "episodes.csv").write_text(
        "env,episode,end_step,length,return,success,chosen_per_actor\n"
        + "".join(f"/,{i},{(i + 1) * 50},50,{-50 + i},{int(i > 3)},25;25\n" for i in range(8))
    )
    if with_q:
        rows = "".join(f"/,{e},{s},{(s // 10) % 2},{int(e == 0)},0.5;0.5,{-e}.0;{-e}.0\n"
                       for e in range(5) for s in range(50))
        header = "env,episode,step,chosen,warmup,probabilities,q_values\n"
    else:
        rows = "".join(f"/,{e},{s},{(s // 10) % 2},0,0.5;0.5\n" for e in range(5) for s in range(50))
        header = "env,episode,step,chosen,warmup,probabilities\n"
    (tmp_path / "selection.csv").write_text(header + rows)


def test_plots_are_png_files(tmp_path):
    write_run(tmp_path)
    written = plot_run(tmp_path, ["prior_free", "top_left"])
    # selection.csv without Q values (an older run): no values.png, the rest as before.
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


def test_values_plot_from_q_values(tmp_path):
    write_run(tmp_path, with_q=True)
    written = plot_run(tmp_path, ["prior_free", "top_left"])
    assert [p.name for p in written][-1] == "values.png"
    assert written[-1].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_value_curves_are_block_means_after_the_warmup():
    header = ["env", "episode", "step", "chosen", "warmup", "probabilities", "q_values"]
    rows = [dict(zip(header, r)) for r in [
        ["/", "0", "0", "0", "1", "0.5;0.5", "0;0"],       # warm-up: left out
        ["/", "0", "1", "0", "0", "0.2;0.8", "-1.0;-3.0"],
        ["/", "0", "2", "1", "0", "0.4;0.6", "-3.0;-5.0"],
        ["/", "0", "3", "1", "0", "0.9;0.1", "-6.0;-2.0"],
    ]]
    x, q, p = value_curves(rows, block=2)
    assert x == [2, 3]
    assert q == [[-2.0, -6.0], [-4.0, -2.0]]
    assert [[round(v, 6) for v in pi] for pi in p] == [[0.3, 0.9], [0.7, 0.1]]
    assert value_curves(rows[:1]) == ([], [], [])


def test_out_of_bound_curves_read_each_actor_s_share_per_episode():
    rows = [
        {"end_step": "50", "latents_out_of_bound": "0.0000;NaN"},
        {"end_step": "100", "latents_out_of_bound": "0.0000;0.2500"},
        {"end_step": "150", "latents_out_of_bound": ""},  # not written: left out
    ]
    steps, series = out_of_bound_curves(rows)
    assert steps == [50, 100]
    assert series[0] == [0.0, 0.0]
    assert series[1][0] != series[1][0] and series[1][1] == 0.25  # NaN, then 25 %
    assert out_of_bound_curves([{"end_step": "5"}]) == ([], [])


def test_values_plot_gains_the_out_of_bound_panel(tmp_path):
    write_run(tmp_path, with_q=True)
    plain = plot_run(tmp_path, ["prior_free", "top_left"])[-1].stat().st_size
    text = (tmp_path / "episodes.csv").read_text().splitlines()
    rows = [text[0] + ",latents_out_of_bound"] + [f"{r},0.0000;0.{i}000" for i, r in enumerate(text[1:])]
    (tmp_path / "episodes.csv").write_text("\n".join(rows) + "\n")
    written = plot_run(tmp_path, ["prior_free", "top_left"])
    assert written[-1].name == "values.png"
    assert written[-1].stat().st_size > plain  # a third panel drawn


def test_prior_samples_plot_groups_by_state_and_kind(tmp_path):
    from apc_bridge.plot import plot_prior, prior_samples

    lines = ["state,kind,a0,a1"]
    lines += [f"0,demonstration,0.6,0.{i}" for i in range(5)]
    lines += [f"0,prior,-0.6,0.{i}" for i in range(7)]
    lines += ["1,prior,0.1,0.2"]
    (tmp_path / "samples.csv").write_text("\n".join(lines) + "\n")
    groups = prior_samples([dict(zip(lines[0].split(","), l.split(","))) for l in lines[1:]])
    assert sorted(groups) == [0, 1]
    assert len(groups[0]["demonstration"]) == 5 and len(groups[0]["prior"]) == 7
    assert groups[0]["prior"][3] == (-0.6, 0.3)
    assert groups[1]["demonstration"] == []
    out = plot_prior(tmp_path)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


WINDOWS_HEADER = ("end_step,decisions,warmup_share,chosen_share,mean_q,q_gap,shared_out_of_bound,"
                  "shared_abs_z,clamped_share,mean_log_pi\n")


def test_window_series_split_each_actor_s_column():
    from apc_bridge.plot import window_series
    rows = [{"chosen_share": "0.5000;0.5000"}, {"chosen_share": "0.9000;0.1000"}]
    assert window_series(rows, "chosen_share") == [[0.5, 0.9], [0.5, 0.1]]


def test_windows_plot_from_windows_csv(tmp_path):
    write_run(tmp_path, with_q=True)
    (tmp_path / "windows.csv").write_text(WINDOWS_HEADER + "".join(
        f"{5000 * (i + 1)},5000,{int(i == 0)},0.{5 + i}000;0.{5 - i}000,{-i}.000;{-2 * i}.000,{i}.5,"
        f"NaN;0.9{i}00,NaN;1.{i}000,0.0000;0.5000,-1.3000;-1.{i}000\n" for i in range(4)))
    written = plot_run(tmp_path, ["prior_free", "top_left"])
    assert [p.name for p in written][-1] == "windows.png"
    assert written[-1].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert written[-1].stat().st_size > 10000
