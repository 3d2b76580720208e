"""Careless and hostile input on the input-output path: one clear line, never a wrong answer.

Each case of the hostile-input review, by cause: names set with the rule files are
read with, inputs checked as strictly as outputs, one column resolution, output
formats from the suffix, argument checks in the estimators, benchmark files through
the package's readers, a memory budget before the optimiser allocates, and raw
library errors said in our words. Plus hypothesis fuzz of input-output data files
and option values.
"""

import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import taylorid as ti
from taylorid import DataError, NotFittedError


def run(*args, timeout=120):
    proc = subprocess.run(
        [sys.executable, "-m", "taylorid.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return proc


def one_line_error(proc, *fragments):
    """Exit 2, no traceback, one line naming the cause."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for f in fragments:
        assert f in lines[0], (f, lines[0])


def _csv(path, names, cols):
    rows = np.column_stack(cols)
    body = "\n".join(",".join(repr(float(v)) for v in r) for r in rows)
    path.write_text(",".join(names) + "\n" + body + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory, duffing_map):
    d = tmp_path_factory.mktemp("hostile_io")
    rng = np.random.default_rng(9)
    u = 0.3 * rng.normal(size=1500)
    y = duffing_map(u)
    t = np.arange(1500) * 0.1
    est = _csv(d / "est.csv", ["t", "force", "pos"], [t[:1000], u[:1000], y[:1000]])
    val = _csv(d / "val.csv", ["t", "force", "pos"], [t[1000:], u[1000:], y[1000:]])
    model = d / "m.json"
    proc = run("fit", est, "-u", "force", "-y", "pos", "--dt", 0.1, "--states", 2,
               "--degrees", "1,3", "--max-iter", 5, "-o", model)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return {"dir": d, "est": est, "val": val, "model": model, "u": u, "y": y}


# ------------------------------------------------------------------ silently wrong
@pytest.mark.parametrize("bad", ["po\u200bs", "po\x1bs", "po\ns"])
def test_names_that_loading_refuses_are_refused_when_set(bad, duffing_map):
    u = 0.3 * np.random.default_rng(0).normal(size=400)
    with pytest.raises(DataError, match="unprintable character"):
        ti.TaylorIOModel(n_states=1, max_iter=0).fit(u, duffing_map(u), output_names=[bad])
    x = np.random.default_rng(1).normal(size=(200, 1))
    with pytest.raises(DataError, match="state name .* unprintable"):
        ti.TaylorModel(degrees=(1,)).fit(x, x_dot=-x, state_names=[bad])


def test_a_zero_width_name_in_a_file_header_is_refused_by_fit(logs, tmp_path):
    u, y = logs["u"][:600], logs["y"][:600]
    data = _csv(tmp_path / "zw.csv", ["force", "po\u200bs"], [u, y])
    proc = run("fit", data, "-u", "force", "-y", "po\u200bs", "--dt", 1, "-o", tmp_path / "m.json")
    one_line_error(proc, "unprintable character U+200B")
    assert not (tmp_path / "m.json").exists()


@pytest.mark.parametrize("value", [0.0, 1e300])
def test_a_constant_input_is_refused(value, duffing_map):
    u = 0.3 * np.random.default_rng(2).normal(size=500)
    U = np.column_stack([u, np.full(500, value)])
    with pytest.raises(DataError, match="Input 'u2' is constant in the estimation data"):
        ti.TaylorIOModel(n_states=1, max_iter=0).fit(U, duffing_map(u))


def test_a_tiny_varying_output_is_not_constant(duffing_map):
    u = 0.3 * np.random.default_rng(3).normal(size=800)
    model = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=0)
    model.fit(u, 1e-200 * duffing_map(u))  # varies: its scale is no reason to refuse it
    assert model.y_std_[0] > 0


def test_one_column_as_input_and_output_is_refused(logs):
    one_line_error(
        run("fit", logs["est"], "-u", "pos", "-y", "pos", "--dt", 1, "-o", logs["dir"] / "x.json"),
        "column 'pos' is given twice (as input and as output)",
    )
    out = logs["dir"] / "x.json"
    one_line_error(
        run("fit", logs["est"], "-u", "force", "-y", "pos,pos", "--dt", 1, "-o", out),
        "column 'pos' is given twice (as output and as output)",
    )
    y = logs["y"][:500]
    with pytest.raises(DataError, match="are the same signal"):
        ti.TaylorIOModel(n_states=1, max_iter=0).fit(y, y)


def test_a_missing_output_column_is_named_not_dropped(logs):
    one_line_error(
        run("simulate", logs["model"], logs["val"], "-y", "nope"),
        "has no column 'nope'",
        "'pos'",
    )


def test_plot_formats_come_from_the_suffix(tmp_path, duffing):
    _, data = duffing
    n = 1500
    csv = _csv(tmp_path / "d.csv", ["t", "x1", "x2", "u"],
               [data.t[:n], data.x[:n, 0], data.x[:n, 1], data.u[:n, 0]])  # fmt: skip
    model = tmp_path / "s.json"
    assert run("fit", csv, "-x", "x1,x2", "-u", "u", "-t", "t", "-o", model).returncode == 0
    pdf = tmp_path / "fig.pdf"
    assert run("validate", model, csv, "-t", "t", "--plot", pdf).returncode == 0
    assert pdf.read_bytes()[:5] == b"%PDF-"
    one_line_error(run("validate", model, csv, "-t", "t", "--plot", tmp_path / "f.jpg"),
                   ".png, .pdf or .svg")  # fmt: skip
    one_line_error(run("validate", model, csv, "-t", "t", "--report", tmp_path / "r.txt"),
                   "ending in .html")  # fmt: skip


def test_an_init_window_as_long_as_the_record_is_refused(logs):
    one_line_error(
        run("validate", logs["model"], logs["val"], "--init-window", 500),
        "leaves no samples to validate on",
    )


def test_an_output_path_naming_a_missing_folder_is_refused(logs):
    target = str(logs["dir"] / "newdir") + os.sep
    one_line_error(
        run("fit", logs["est"], "-u", "force", "-y", "pos", "--dt", 1, "-o", target),
        "is it a folder?",
    )
    assert not os.path.exists(target.rstrip(os.sep))


def test_datetime64_times_are_seconds_not_microseconds():
    t = np.arange(400) * 0.05
    x = np.column_stack([np.sin(t), np.cos(t)])
    stamps = np.datetime64("2026-01-01T00:00:00") + np.round(t * 1e6).astype(np.int64).astype(
        "timedelta64[us]"
    )
    a = ti.TaylorModel(degrees=(1,), differentiation="fd").fit(x, t=t)
    b = ti.TaylorModel(degrees=(1,), differentiation="fd").fit(x, t=stamps)
    np.testing.assert_allclose(b.coef_, a.coef_, atol=1e-9)


def test_a_fractional_init_window_is_refused(logs):
    model = ti.load_model(logs["model"])
    with pytest.raises(DataError, match="whole number of samples"):
        model.predict(logs["u"][1000:], logs["y"][1000:], init_window=4.7)


# --------------------------------------------------------------------- tracebacks
@pytest.mark.parametrize("dt", ["4", [4], -1.0, float("nan"), True])
def test_a_bad_sample_time_is_one_line(dt, duffing_map):
    u = 0.3 * np.random.default_rng(4).normal(size=300)
    with pytest.raises(DataError, match="sample time dt must be a positive number"):
        ti.TaylorIOModel(n_states=1, max_iter=0).fit(u, duffing_map(u), dt=dt)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"window": -3}, "window must be an integer of at least 2"),
        ({"block_rows": 1}, "block_rows must be an integer of at least 2"),
        ({"stress_factor": 0}, "stress_factor must be a positive number"),
        ({"validation_fraction": "0.2"}, "validation_fraction must be between"),
    ],
)
def test_bad_parameters_are_refused_before_any_work(params, message, duffing_map):
    u = 0.3 * np.random.default_rng(5).normal(size=300)
    with pytest.raises(DataError, match=message):
        ti.TaylorIOModel(n_states=1, **params).fit(u, duffing_map(u))


def test_score_without_outputs_and_callables_before_fit_are_one_line(logs):
    model = ti.load_model(logs["model"])
    with pytest.raises(DataError, match="score needs the measured outputs"):
        model.score(logs["u"][1000:])
    with pytest.raises(NotFittedError):
        ti.TaylorModel().f(0.0, [1.0])
    with pytest.raises(NotFittedError):
        _ = ti.TaylorIOModel().system_


@pytest.mark.parametrize("spoil", ["no_variable", "text", "folder", "fifo"])
def test_a_spoilt_benchmark_folder_is_one_line(spoil, tmp_path):
    folder = tmp_path / "silverbox"
    folder.mkdir()
    target = folder / "SNLS80mV.mat"
    if spoil == "no_variable":
        from scipy.io import savemat

        savemat(target, {"V2": np.zeros(10)})
    elif spoil == "text":
        target.write_text("this is not a MATLAB file\n")
    elif spoil == "folder":
        target.mkdir()
    else:
        os.mkfifo(target)
    proc = run("benchmark", "silverbox", "--data", folder, timeout=60)
    one_line_error(proc, "SNLS80mV.mat")


# -------------------------------------------------------------- hangs and memory
def test_the_optimiser_budget_is_checked_before_it_allocates(duffing_map, monkeypatch):
    import time

    import taylorid.utils._memory as memory

    monkeypatch.setattr(memory, "available_memory", lambda: 200 * 2**20)  # 200 MiB free
    rng = np.random.default_rng(6)
    U = rng.normal(size=(2000, 30))
    y = duffing_map(0.3 * U[:, 0])
    t0 = time.perf_counter()
    with pytest.raises(DataError, match=r"The simulation-error fit .* GiB.*fewer states") as err:
        ti.TaylorIOModel(n_states="auto").fit(U, y)
    assert time.perf_counter() - t0 < 10  # refused at once, not after minutes
    assert "--chunk" not in str(err.value)


def test_window_counting_matches_the_windows_cut():
    from taylorid import Record
    from taylorid.dynamics import make_windows
    from taylorid.simulation._windows import count_windows

    recs = [
        Record(u=np.zeros((K, 1)), y=np.zeros((K, 1)), x=np.zeros((K, 2))) for K in (500, 777, 130)
    ]
    for length, burn in ((128, 20), (256, 0), (129, 128)):
        win = make_windows(recs, length, burn)
        assert count_windows([500, 777, 130], length, burn) == len(win.x0)


# -------------------------------------------------------------- unclear messages
def test_messages_name_the_files_own_columns(logs, tmp_path):
    u, y = logs["u"][:600].copy(), logs["y"][:600]
    u[17] = np.nan
    data = _csv(tmp_path / "nan.csv", ["force", "pos"], [u, y])
    proc = run("fit", data, "-u", "force", "-y", "pos", "--dt", 1, "-o", tmp_path / "m.json")
    one_line_error(proc, "'force'")
    assert "'u1'" not in proc.stderr


def test_lags_errors_talk_about_lags(logs):
    one_line_error(
        run("fit", logs["est"], "-u", "force", "-y", "pos", "--dt", 1, "--lags", "a,b",
            "-o", logs["dir"] / "x.json"),
        "--lags takes integers",
    )  # fmt: skip


def test_a_decreasing_time_column_is_called_decreasing(logs, tmp_path):
    t = np.arange(600.0)[::-1]
    data = _csv(tmp_path / "rev.csv", ["t", "force", "pos"], [t, logs["u"][:600], logs["y"][:600]])
    one_line_error(
        run("fit", data, "-u", "force", "-y", "pos", "--time", "t", "-o", tmp_path / "m.json"),
        "decreases at row 2",
    )


def test_a_file_with_some_outputs_is_told_which_are_missing(logs, tmp_path):
    model = ti.load_model(logs["model"])
    model.output_names_ = ["pos", "speed"]  # as a two-output model would name them
    from taylorid.cli._io_jobs import simulate_io_file

    model.n_outputs_ = 2
    with pytest.raises(
        DataError, match=r"has the output column\(s\) \['pos'\] but not \['speed'\]"
    ):
        simulate_io_file(model, logs["val"])


def test_raw_library_errors_are_said_in_our_words(logs):
    one_line_error(run("equations", logs["model"], "--precision", -1), "--precision takes 0 to 17")


# ------------------------------------------------------------------------- fuzz
@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    text=st.text(
        alphabet=st.sampled_from(list("0123456789.,-e\n\t ;xyz_\u200b\x1bNnaInf")), max_size=200
    )
)
def test_fuzzed_input_output_files_give_one_line_or_a_model(text, tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    data = d / "f.csv"
    data.write_text("u,y\n" + text, encoding="utf-8")
    proc = run("fit", data, "-u", "u", "-y", "y", "--dt", 1, "--states", 1, "--max-iter", 1,
               "-o", d / "m.json", timeout=60)  # fmt: skip
    assert "Traceback" not in proc.stderr
    assert proc.returncode in (0, 2)
    if proc.returncode == 2:
        assert len([ln for ln in proc.stderr.splitlines() if ln.strip()]) == 1


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    option=st.sampled_from(
        ["--states", "--lags", "--degrees", "--max-iter", "--dt", "--init-window", "--precision"]
    ),
    value=st.text(alphabet=st.sampled_from(list("0123456789-,.a \u200b")), min_size=0, max_size=8),
)
def test_fuzzed_option_values_give_one_line(option, value, logs):
    if option in ("--init-window",):
        args = ["validate", logs["model"], logs["val"], option, value]
    elif option == "--precision":
        args = ["equations", logs["model"], option, value]
    else:
        args = ["fit", logs["est"], "-u", "force", "-y", "pos", option, value,
                "--max-iter" if option != "--max-iter" else "--states", 1,
                "-o", logs["dir"] / "fz.json"]  # fmt: skip
        if option != "--dt":
            args[4:4] = ["--dt", "1"]
    proc = run(*args, timeout=180)  # a fit that compiles the kernels: 34 s on an idle machine
    assert "Traceback" not in proc.stderr
    assert proc.returncode in (0, 1, 2)
