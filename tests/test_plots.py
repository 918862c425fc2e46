"""Tests of pinilc.output.plots.

The Trial/Experiment objects here are SYNTHETIC (decaying sines made up in this file, not
simulation output): they exist only to exercise the plotting code (axes, curves, labels,
units, files), not to check any physics.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from pinilc.errors import InvalidParameterError  # noqa: E402
from pinilc.output import plots  # noqa: E402
from pinilc.sim.results.experiment import Experiment, Trial  # noqa: E402
from pinilc.sim.scenario import Scenario  # noqa: E402

K = 201  # samples per synthetic trial


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def synthetic_trial(iteration: int, rng, *, adaptive=True, status="ok", k=K) -> Trial:
    """A made-up trial whose errors shrink with the iteration number."""
    t = np.linspace(0.0, 4.0, k)
    scale = 0.5 ** iteration
    e = scale * np.stack([np.sin((j + 1) * t) for j in range(3)], axis=1)
    e += 1e-3 * scale * rng.standard_normal(e.shape)
    edot = scale * np.stack([(j + 1) * np.cos((j + 1) * t) for j in range(3)], axis=1)
    qd = np.stack([np.sin(np.pi * t / 4), np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)], axis=1)
    zeros = np.zeros(k)
    return Trial(
        iteration=iteration, t=t, q=qd - e, v=-edot, qd=qd, vd=np.zeros_like(qd), e=e,
        edot=edot, tau=rng.standard_normal((k, 3)), motor_torque=zeros, nut_force=zeros,
        lam=zeros + 0.2, theta=(np.cumsum(rng.standard_normal((k, 5)), axis=0) * scale
                                if adaptive else None),
        disturbance_amplitude=float(rng.uniform(-1, 1)),
        max_abs_e=np.abs(e).max(axis=0), max_abs_edot=np.abs(edot).max(axis=0),
        rms_e=np.sqrt((e ** 2).mean(axis=0)), rms_edot=np.sqrt((edot ** 2).mean(axis=0)),
        status=status, message="" if status == "ok" else "synthetic divergence", steps=k - 1)


def synthetic_experiment(n=5, seed=0, adaptive=True, diverged_last=False,
                         **scenario) -> Experiment:
    rng = np.random.default_rng(seed)
    trials = [synthetic_trial(i, rng, adaptive=adaptive,
                              status="diverged" if diverged_last and i == n else "ok")
              for i in range(1, n + 1)]
    sc = Scenario.paper().replace(**scenario) if scenario else Scenario.paper()
    status = "diverged" if diverged_last else "ok"
    return Experiment(scenario=sc, trials=trials, status=status, seed=seed)


def _labels(ax):
    return ax.get_ylabel()


# ----------------------------------------------------------------------------- Figs. 3, 4
@pytest.mark.parametrize("func, unit1, symbol", [
    (plots.position_errors, "[rad of screw rotation]", "e_1"),
    (plots.velocity_errors, "[rad/s of screw rotation]", r"\dot e_1"),
], ids=["fig3", "fig4"])
def test_time_series_screw_angle(func, unit1, symbol):
    fig = func(synthetic_experiment(n=5))
    assert isinstance(fig, Figure)
    axes = fig.get_axes()
    assert len(axes) == 3, "one axes per joint"
    for ax in axes:
        assert len(ax.get_lines()) == 5 + 1, "one curve per iteration plus the zero line"
    assert unit1 in axes[0].get_ylabel() and symbol in axes[0].get_ylabel()
    rate = "/s" if func is plots.velocity_errors else ""
    for ax in axes[1:]:
        assert ax.get_ylabel().endswith(f"[rad{rate}]"), ax.get_ylabel()
    assert axes[-1].get_xlabel() == "t [s]"
    fig_no = "Fig. 3" if func is plots.position_errors else "Fig. 4"
    assert fig_no in fig.get_suptitle()
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [f"iteration {i}" for i in range(1, 6)]


@pytest.mark.parametrize("coordinate", ["nut_position", "direct"])
def test_time_series_units_in_metres(coordinate):
    exp = synthetic_experiment(n=3, coordinate=coordinate)
    assert "[m of nut travel]" in plots.position_errors(exp).get_axes()[0].get_ylabel()
    assert "[m/s of nut travel]" in plots.velocity_errors(exp).get_axes()[0].get_ylabel()


def test_curves_hold_the_data():
    exp = synthetic_experiment(n=2)
    ax = plots.position_errors(exp).get_axes()[1]
    x, y = ax.get_lines()[1].get_data()
    np.testing.assert_array_equal(x, exp.trials[1].t, err_msg="time axis of iteration 2")
    np.testing.assert_array_equal(y, exp.trials[1].e[:, 1], err_msg="e_2 of iteration 2")


def test_many_iterations_use_a_colour_bar():
    exp = synthetic_experiment(n=plots.MAX_LEGEND_ITERATIONS + 3)
    fig = plots.position_errors(exp)
    axes = [ax for ax in fig.get_axes() if ax.get_label() != "<colorbar>"]
    assert len(fig.get_axes()) == 4, "three joints plus a colour bar"
    assert all(len(ax.get_lines()) == plots.MAX_LEGEND_ITERATIONS + 4 for ax in axes)
    assert not fig.legends, "no legend when a colour bar is drawn"


def test_diverged_trial_is_marked():
    exp = synthetic_experiment(n=3, diverged_last=True)
    fig = plots.position_errors(exp)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[-1] == "iteration 3 (diverged)"
    assert "diverged" in fig.get_suptitle()


# ----------------------------------------------------------------------------- Fig. 5
def test_max_errors():
    exp = synthetic_experiment(n=5)
    fig = plots.max_errors(exp)
    axes = fig.get_axes()
    assert len(axes) == 2
    for ax, metric in zip(axes, ("max_abs_e", "max_abs_edot"), strict=True):
        assert ax.get_yscale() == "log"
        lines = ax.get_lines()
        assert len(lines) == 3, "one curve per joint"
        for j, line in enumerate(lines):
            x, y = line.get_data()
            np.testing.assert_array_equal(x, [1, 2, 3, 4, 5], err_msg="iterations on x")
            np.testing.assert_allclose(y, exp.metric_array(metric)[:, j], rtol=0, atol=0,
                                       err_msg=f"{metric} of joint {j + 1}")
    assert axes[0].get_ylabel().endswith("[rad]")
    assert axes[1].get_ylabel().endswith("[rad/s]")
    legend = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert legend[0] == "joint 1 (lift) [rad of screw rotation]"
    assert "Fig. 5" in fig.get_suptitle()
    fig_m = plots.max_errors(synthetic_experiment(n=2, coordinate="direct"))
    assert fig_m.get_axes()[0].get_ylabel().endswith("[m (joint 1), rad]")
    assert fig_m.get_axes()[1].get_ylabel().endswith("[m/s (joint 1), rad/s]")


# ----------------------------------------------------------------------------- Figs. 6, 7
@pytest.mark.parametrize("quantity, fig_no, unit", [("edot", "Fig. 6", "rad/s"),
                                                    ("e", "Fig. 7", "rad")])
def test_screw_errors(quantity, fig_no, unit):
    exps = {"f = 0.15": synthetic_experiment(n=5, seed=1),
            "f = 0.19": synthetic_experiment(n=5, seed=2, friction=0.19),
            "quoted": synthetic_experiment(n=4, seed=3, lambda_up=0.3064, lambda_down=0.1428)}
    fig = plots.screw_errors(exps, quantity=quantity)
    (ax,) = fig.get_axes()
    lines = ax.get_lines()
    assert len(lines) == 3 + 1, "one curve per label plus the zero line"
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[0].startswith("f = 0.15 ($\\Lambda_u$ = 0.2067")
    assert "0.3064" in labels[2] and "0.1428" in labels[2]
    assert ax.get_ylabel().endswith(f"[{unit} of screw rotation]")
    assert fig_no in fig.get_suptitle() and "iteration 4, 5" in fig.get_suptitle()
    # the curve is joint 1 of the final trial
    np.testing.assert_array_equal(lines[2].get_data()[1],
                                  getattr(exps["quoted"].trials[-1], quantity)[:, 0],
                                  err_msg="joint-1 curve of the final iteration")


def _coinciding_pair():
    """Two experiments whose joint-1 curves differ by 0.1 % (quoted vs eq. (4) Lambdas)."""
    a = synthetic_experiment(n=2, seed=4, lambda_up=0.2064, lambda_down=0.1046)
    b = synthetic_experiment(n=2, seed=4)
    for tr in b.trials:
        tr.e = tr.e * 1.001
        tr.edot = tr.edot * 1.001
    c = synthetic_experiment(n=2, seed=5, friction=0.19)
    for tr in c.trials:
        tr.e = tr.e * 1.5
        tr.edot = tr.edot * 1.5
    return {"quoted f=0.15 (0.2064/0.1046)": a, "eq. (4) f=0.15": b, "eq. (4) f=0.19": c}


def _styles(ax):
    return [(line.get_linestyle(), line.get_marker(), line.get_linewidth(), line.get_color())
            for line in ax.get_lines()[:-1]]  # the zero line is drawn last


def test_screw_errors_distinguishes_coinciding_curves():
    fig = plots.screw_errors(_coinciding_pair(), quantity="e")
    (ax,) = fig.get_axes()
    styles = _styles(ax)
    assert len(set(styles)) == 3, f"curves drawn alike: {styles}"
    assert len({(ls, m) for ls, m, _, _ in styles}) == 3, "line style + marker must differ"
    assert styles[0][2] > styles[1][2], "a curve drawn on top is thinner than the one below"
    notes = [t.get_text() for t in ax.texts]
    assert len(notes) == 1, notes
    assert ("'eq. (4) f=0.15' lies on 'quoted f=0.15 (0.2064/0.1046)' (largest difference "
            "0.1 % of the peak)") in notes[0]
    assert "f=0.19" not in notes[0], "distinct curves are not named as coinciding"


def test_screw_errors_labels_do_not_repeat_the_lambdas():
    labels = [t.get_text() for t in
              plots.screw_errors(_coinciding_pair(), quantity="e").legends[0].get_texts()]
    assert labels[0] == "quoted f=0.15 (0.2064/0.1046)", "Lambdas already in the label"
    assert labels[1] == "eq. (4) f=0.15 ($\\Lambda_u$ = 0.2067, $\\Lambda_d$ = 0.1047)"


def test_screw_errors_without_coincidence_has_no_note():
    b = synthetic_experiment(n=2, seed=2, friction=0.19)
    for tr in b.trials:
        tr.edot = tr.edot * (1.0 + 1.5 * plots.COINCIDE_RTOL)
    fig = plots.screw_errors({"a": synthetic_experiment(n=2, seed=2), "b": b})
    assert list(fig.get_axes()[0].texts) == []


def test_screw_errors_picks_iteration_and_rejects_bad_input():
    exp = synthetic_experiment(n=3)
    fig = plots.screw_errors({"a": exp}, quantity="e", iteration=2)
    np.testing.assert_array_equal(fig.get_axes()[0].get_lines()[0].get_data()[1],
                                  exp.trials[1].e[:, 0], err_msg="iteration 2 picked")
    with pytest.raises(InvalidParameterError, match=r"`iteration` = 7.*1, 2, 3"):
        plots.screw_errors({"a": exp}, iteration=7)
    with pytest.raises(InvalidParameterError, match=r"`quantity` = 'q'"):
        plots.screw_errors({"a": exp}, quantity="q")
    with pytest.raises(InvalidParameterError, match=r"`experiments`.*one joint-1 coordinate"):
        plots.screw_errors({"a": exp, "b": synthetic_experiment(n=3, coordinate="direct")})
    with pytest.raises(InvalidParameterError, match=r"`experiments`.*non-empty dict"):
        plots.screw_errors({})


# ----------------------------------------------------------------------------- extras
def _step_rows(coordinates=("screw_angle", "direct")):
    return [{"coordinate": c, "dt": dt, "iteration": i, "joint": j, "max_abs_e": dt * 0.5 ** i}
            for c in coordinates for dt in (1e-4, 5e-5, 2.5e-5)
            for i in range(1, 6) for j in (1, 2, 3)]


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_step_convergence():
    fig = plots.step_convergence(_step_rows())
    axes = fig.get_axes()
    assert len(axes) == 4, "joint 1 in m, joint 1 in rad, joint 2, joint 3"
    assert [len(ax.get_lines()) for ax in axes] == [3, 3, 6, 6], "curves per (coordinate, dt)"
    for ax in axes:
        assert ax.get_yscale() == "log"
    assert axes[0].get_ylabel().endswith("[m]") and "direct" in axes[0].get_title(loc="left")
    assert axes[1].get_ylabel().endswith("[rad]") and "screw_angle" in axes[1].get_title(
        loc="left")
    assert axes[2].get_ylabel().endswith("[rad]")
    assert "not a figure of the paper" in fig.get_suptitle()
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [
        "direct", "screw_angle", "dt = 0.0001 s", "dt = 5e-05 s", "dt = 2.5e-05 s"]
    # same colour per coordinate, one line style / marker per step
    lines = axes[2].get_lines()
    assert len({line.get_color() for line in lines}) == 2
    assert len({(line.get_linestyle(), line.get_marker()) for line in lines}) == 3
    with pytest.raises(InvalidParameterError, match=r"`table\[0\]`.*max_abs_e"):
        plots.step_convergence([{"coordinate": "direct", "dt": 1e-4}])


def test_step_convergence_layout_leaves_labels_and_data_clear():
    """Nothing clipped or overlapping: y-labels inside the figure and apart, the legend
    outside every axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = plots.step_convergence(_step_rows(("screw_angle", "nut_position", "direct")))
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    page = fig.bbox
    labels = [ax.yaxis.label.get_window_extent(renderer) for ax in fig.get_axes()]
    for box in labels:
        assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 <= box.y1 <= \
            page.y1, f"a y-label is clipped: {box} outside {page}"
    for i in range(len(labels)):
        for j in range(i + 1, len(labels)):
            assert not _overlap(labels[i], labels[j]), f"y-labels {i} and {j} collide"
    legend = fig.legends[0].get_window_extent(renderer)
    for ax in fig.get_axes():
        assert not _overlap(legend, ax.get_window_extent(renderer)), "legend covers an axes"


def test_step_convergence_one_coordinate():
    fig = plots.step_convergence(_step_rows(("nut_position",)))
    axes = fig.get_axes()
    assert len(axes) == 3
    assert axes[0].get_ylabel().endswith("[m]")
    assert axes[0].get_title(loc="left") == "joint 1 (lift)"


@pytest.mark.parametrize("per_iteration", [False, True], ids=["bars", "lines"])
def test_baselines(per_iteration):
    exps = {"adaptive_ilc": synthetic_experiment(n=5, seed=1),
            "pd": synthetic_experiment(n=5, seed=2, controller="pd", adaptive=False),
            "computed_torque": synthetic_experiment(n=3, seed=3, controller="computed_torque",
                                                    adaptive=False, diverged_last=True)}
    fig = plots.baselines(exps, per_iteration=per_iteration)
    axes = fig.get_axes()
    assert len(axes) == 3, "one axes per joint"
    for j, ax in enumerate(axes):
        if per_iteration:
            assert len(ax.get_lines()) == 3
        else:
            heights = [p.get_height() for p in ax.patches]
            expected = [exp.metric_array("max_abs_e")[-1, j] for exp in exps.values()]
            np.testing.assert_allclose(heights, expected, rtol=0, atol=0,
                                       err_msg=f"bar heights of joint {j + 1}")
        assert ax.get_yscale() == "log"
        assert ax.get_ylabel().endswith("[rad of screw rotation]" if j == 0 else "[rad]")
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[2] == "computed_torque (diverged at iteration 3)"


def test_theta_history():
    fig = plots.theta_history(synthetic_experiment(n=4))
    axes = fig.get_axes()
    assert len(axes) == 5
    assert all(len(ax.get_lines()) == 4 for ax in axes)
    assert "eq. (7)" in fig.get_suptitle()
    with pytest.raises(InvalidParameterError, match=r"`experiment`.*'pd'.*adaptive_ilc"):
        plots.theta_history(synthetic_experiment(n=2, controller="pd", adaptive=False))


def test_experiment_plot_delegates():
    exp = synthetic_experiment(n=2)
    for kind, n_axes in (("position_errors", 3), ("velocity_errors", 3), ("max_errors", 2),
                         ("theta", 5)):
        assert len(exp.plot(kind=kind).get_axes()) == n_axes, kind


def test_no_pyplot_figures_are_left_open():
    before = len(plt.get_fignums())
    plots.position_errors(synthetic_experiment(n=2))
    assert len(plt.get_fignums()) == before, "plots must not register figures with pyplot"


def test_joint_units():
    assert plots.joint_units("screw_angle", "edot") == ("rad/s of screw rotation", "rad/s",
                                                          "rad/s")
    assert plots.joint_units("nut_position", "tau") == ("N m of motor torque", "N m", "N m")
    assert plots.joint_units("direct", "tau") == ("N of nut force", "N m", "N m")
    with pytest.raises(InvalidParameterError, match=r"`coordinate` = 'polar'"):
        plots.joint_units("polar")
    with pytest.raises(InvalidParameterError, match=r"`coordinate` = 'polar'"):
        plots.joint_units("polar", "tau")


# ----------------------------------------------------------------------------- colours
@pytest.mark.parametrize("n", [1, 5, 10, 11, 30])
def test_iteration_colours_are_readable_on_white(n):
    colours = plots._iteration_colours(n)
    assert len(colours) == n
    for c in colours:
        assert plots.contrast_on_white(c) >= plots.MIN_CONTRAST, f"{c} is too pale on white"
    assert len({tuple(np.round(matplotlib.colors.to_rgba(c), 6)) for c in colours}) == n


def test_contrast_on_white_reference_values():
    assert plots.contrast_on_white("black") == pytest.approx(21.0)
    assert plots.contrast_on_white("white") == pytest.approx(1.0)
    # viridis' yellow-green end (iteration 5 of Figs. 3-4 if viridis were used)
    assert plots.contrast_on_white("#bddf26") < 2.0


def test_fig3_iteration_five_is_readable():
    fig = plots.position_errors(synthetic_experiment(n=5))
    for ax in fig.get_axes():
        colours = [line.get_color() for line in ax.get_lines()[:5]]
        assert len(set(colours)) == 5
        assert min(plots.contrast_on_white(c) for c in colours) >= plots.MIN_CONTRAST


# ----------------------------------------------------------------------------- control input
@pytest.mark.parametrize("coordinate, first", [("screw_angle", "$T$ [N m]"),
                                               ("nut_position", "$T$ [N m]"),
                                               ("direct", "$F$ [N]")])
def test_control_input(coordinate, first):
    exp = synthetic_experiment(n=3, coordinate=coordinate)
    fig = plots.control_input(exp)
    axes = fig.get_axes()
    assert len(axes) == 3
    assert axes[0].get_ylabel() == first
    assert axes[1].get_ylabel() == "$\\tau_2$ [N m]" and axes[2].get_ylabel() == "$\\tau_3$ [N m]"
    for j, ax in enumerate(axes):
        lines = ax.get_lines()
        assert len(lines) == 3 + 1, "one curve per iteration plus the zero line"
        np.testing.assert_array_equal(lines[2].get_data()[1], exp.trials[2].tau[:, j],
                                      err_msg=f"tau of joint {j + 1}, iteration 3")
    assert [t.get_text() for t in fig.legends[0].get_texts()] == [
        "iteration 1", "iteration 2", "iteration 3"]
    assert "Control input" in fig.get_suptitle()
    with pytest.raises(InvalidParameterError, match="`experiment`"):
        plots.control_input(Experiment(scenario=Scenario.paper()))


# ----------------------------------------------------------------------------- sweep labels
def test_sweep_axis_label():
    assert plots.sweep_axis_label("friction") == "friction [-]"
    assert plots.sweep_axis_label("thread_angle") == "thread_angle [deg]"
    assert plots.sweep_axis_label("pitch") == "pitch [m]"
    assert plots.sweep_axis_label("coordinate") == "coordinate"
    with pytest.raises(InvalidParameterError, match="`key` = 'frict'"):
        plots.sweep_axis_label("frict")


# ----------------------------------------------------------------------------- save_figure
def test_save_figure_png_svg(tmp_path):
    fig = plots.max_errors(synthetic_experiment(n=3))
    stem = tmp_path / "sub" / "fig5"
    written = plots.save_figure(fig, stem)
    assert written == [tmp_path / "sub" / "fig5.png", tmp_path / "sub" / "fig5.svg"]
    png, svg = written
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 1000
    text = svg.read_text()
    assert "<svg" in text and len(text) > 1000
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["fig5.png", "fig5.svg"], \
        "no temporary files left"
    # SVG carries no date and fixed ids: the same figure built again gives the same bytes
    again = plots.save_figure(plots.max_errors(synthetic_experiment(n=3)), tmp_path / "again",
                              formats="svg")
    assert again[0].read_text() == text


def test_save_figure_failure_leaves_nothing(tmp_path, monkeypatch):
    fig = plots.max_errors(synthetic_experiment(n=2))

    def broken(*args, **kwargs):
        raise RuntimeError("disk full (simulated)")

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        plots.save_figure(fig, tmp_path / "fig")
    assert list(tmp_path.iterdir()) == [], "a failed save leaves no file, final or temporary"


def test_save_figure_rejects_bad_format(tmp_path):
    fig = plots.max_errors(synthetic_experiment(n=2))
    with pytest.raises(InvalidParameterError, match=r"`formats` = 'bmpx'.*png"):
        plots.save_figure(fig, tmp_path / "fig", formats=("png", "bmpx"))
    assert list(tmp_path.iterdir()) == [], "formats are checked before anything is written"
