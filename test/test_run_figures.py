"""A run's figures as ``ric run`` and ``ric plot`` draw them: none with ``--no-plots``
(or its older spelling ``--no-plot``), all of them (the PNGs and ``arm.gif`` at the run's
pace) from the run's folder afterwards (a short in-process paper run, no DDS)."""

from __future__ import annotations

from PIL import Image

from ric_bringup import cli
from ric_bringup.analysis.animation import FPS

DURATION_S = 0.3


def test_both_spellings_mean_the_same_flag():
    parse = cli.build_parser().parse_args
    assert parse(["run", "--no-plots"]).no_plot is True
    assert parse(["run", "--no-plot"]).no_plot is True
    assert parse(["run"]).no_plot is False


def test_a_run_with_no_plots_draws_none_and_ric_plot_draws_them_later(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--transport", "inproc", "--duration", str(DURATION_S), "--out", str(out)]
    assert cli.main([*argv, "--no-plots"]) == 0
    assert "figure:" not in capsys.readouterr().out
    assert not list(out.glob("*.png")) and not list(out.glob("*.gif"))
    assert cli.main(["plot", str(out)]) == 0
    printed = [line.split("figure: ")[1] for line in capsys.readouterr().out.splitlines()]
    names = {p.rsplit("/", 1)[-1] for p in printed}
    assert names == {
        "posture_and_joints.png",
        "crank.png",
        "torques.png",
        "impedance_residual.png",
        "arm.gif",
    }
    gif = Image.open(out / "arm.gif")
    assert gif.n_frames == round(DURATION_S * FPS) + 1  # a frame every 1/FPS simulated s
    assert gif.info["duration"] == round(1000 / FPS)
