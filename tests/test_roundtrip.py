"""Every model a fit can return is saved, read back and simulated to the bit.

The cases are generated, not listed: each fit below is run with its selection on, and
every candidate it refined (``candidates_``, whatever the selection builds: linear,
each lower degree, ridge, branched, hysteretic, pruned) goes through save, load and
simulate. A structure kind that is registered but that no fit here returns fails
`test_every_registered_kind_is_covered`: a kind added later must be covered too.
Degenerate parameters (a hysteresis whose ``beta`` and ``gamma`` vanish, or whose
``cosh q`` equals ``sinh q`` in floating point; branches of zero weight) are built
directly. The CLI is checked the same way: what ``fit`` writes, ``simulate`` reads.
"""

import subprocess
import sys

import numpy as np
import pytest

from taylorid import ModelFileError, TaylorIOModel, TaylorSystem, load_model, save_model
from taylorid.structures import add_branches, structure_kinds


def _record(K, seed, p=1):
    """A 2-state plant with a cubic stiffness and a saturating input, ``p`` outputs."""
    rng = np.random.default_rng(seed)
    u = 0.5 * rng.normal(size=(K, 1))
    x = np.zeros(2)
    y = np.empty((K, p))
    for k in range(K):
        y[k] = [x[0], x[1] + 0.2 * x[0]][:p]
        x = np.array(
            [
                0.85 * x[0] + 0.25 * x[1],
                -0.25 * x[0] + 0.8 * x[1] + np.tanh(2 * u[k, 0]) - 0.2 * x[0] ** 3,
            ]
        )
    return u, y + 1e-3 * rng.normal(size=y.shape)


#: The fits whose candidates are checked: each a different way into the selection.
FITS = {
    "short record, defaults": ({}, 400),
    "state form, given order": ({"n_states": 2, "max_iter": 15}, 1500),
    "lagged form": ({"structure": "lagged", "lags": (2, 2), "max_iter": 15}, 1200),
    "two outputs": ({"n_states": 2, "max_iter": 10, "hysteresis": False, "p": 2}, 1200),
    "continuous time": ({"n_states": 2, "time": "continuous", "max_iter": 10}, 1200),
}


@pytest.fixture(scope="module")
def fits():
    """Each fit of `FITS` once, with 300 later samples to simulate."""
    out = {}
    for name, (params, K) in FITS.items():
        params = dict(params)
        p = params.pop("p", 1)
        u, y = _record(K + 300, 3, p)
        out[name] = (TaylorIOModel(**params).fit(u[:K], y[:K], dt=0.1), u[K:], y[K:])
    return out


def _same_run(a, b, u, y):
    w = max(a.min_init_window, 1) + 2
    sa, sb = a.simulate(u, y=y, init_window=w), b.simulate(u, y=y, init_window=w)
    np.testing.assert_array_equal(sa.y, sb.y)
    np.testing.assert_array_equal(sa.x, sb.x)
    x0 = np.linspace(-0.1, 0.1, a.n_states_)
    np.testing.assert_array_equal(a.simulate(u, x0=x0).y, b.simulate(u, x0=x0).y)


@pytest.mark.parametrize("fit", sorted(FITS))
def test_every_candidate_reads_back_bit_identically(fits, fit, tmp_path):
    model, u, y = fits[fit]
    assert model.candidates_, "the fit kept no candidates"
    for name, cand in model.candidates_.items():
        path = tmp_path / "m.json"
        save_model(cand, path)
        back = load_model(path)
        np.testing.assert_array_equal(back.theta_, cand.theta_, err_msg=name)
        assert back.form_.kind == cand.form_.kind, name
        assert back.degrees_ == cand.degrees_, name
        assert back.equations() == cand.equations(), name
        _same_run(cand, back, u, y)


@pytest.mark.parametrize("fit", sorted(FITS))
def test_lower_degree_candidates_keep_their_own_degrees(fits, fit):
    """The model of degrees (1, 2) says (1, 2), and its file holds that basis."""
    model, _, _ = fits[fit]
    for name, cand in model.candidates_.items():
        basis = cand.system_.to_dict()["structure"]
        degrees = basis["basis_f" if "basis_f" in basis else "basis"]["degrees"]
        assert tuple(d for d in degrees if d) == cand.degrees_, name
        if name.startswith("linear"):
            assert cand.degrees_ == (1,), name


def test_a_candidate_of_lower_degree_than_asked_reads_back(fits, tmp_path):
    """The case a user met on a short record: the estimator asked for degrees (1, 2, 3),
    the selection returned the model of degrees (1, 2). The file holds that model's own
    basis, and it reads back as the model of degrees (1, 2)."""
    from taylorid.latent._taylor import state_space_bases
    from taylorid.structures import StateSpaceStructure

    model, u, y = fits["state form, given order"]
    linear = model.candidates_["linear"]
    n, m, p = 2, 1, 1
    lib_f, lib_g = state_space_bases(n, m, (2,), True, [], True, False)
    F = np.zeros((n, lib_f.n_output_features_))
    G = np.zeros((p, lib_g.n_output_features_))
    F[:, 1 : 1 + n + m] = linear.coef_[:, 1 : 1 + n + m]  # the bias, then degree 1
    F[:, -1] = 0.01
    G[:, 1 : 1 + n] = linear.coef_output_[:, 1 : 1 + n]
    form = StateSpaceStructure(n, m, p, lib_f, lib_g, F, G, F == F, G == G)
    system = TaylorSystem(
        form, form.pack(F, G), input_names=["u"], output_names=["y"], state_names=["x1", "x2"],
        time="discrete", dt=0.1, scaling=model.scaling_, linear=model.linear_,
    )  # fmt: skip
    low = TaylorIOModel.from_system(system, **model.get_params())
    assert model.get_params()["degrees"] == (1, 2, 3) and low.degrees_ == (1, 2)
    save_model(low, tmp_path / "low.json")
    back = load_model(tmp_path / "low.json")
    assert back.degrees_ == (1, 2)
    _same_run(low, back, u, y)


def _system_dict(model, form, theta):
    d = model.system_.to_dict()
    d["structure"] = {"kind": form.kind, **form.to_dict(theta)}
    return d


def _branched_lagged(fits):
    model = fits["lagged form"][0].candidates_["linear"]  # plain lagged: branches added here
    rows = model.form_.branch_shape()[1]
    form, theta = add_branches(model.form_, model.theta_, ("tanh",), 0.5 * np.ones((rows, 1)))
    return model, form, theta


def test_branches_on_the_lagged_form_read_back(fits):
    model, form, theta = _branched_lagged(fits)
    system = TaylorSystem.from_dict(_system_dict(model, form, theta))
    back = TaylorSystem.from_dict(system.to_dict())
    np.testing.assert_array_equal(back.theta, theta)
    u = np.sin(np.arange(100) / 5.0)[:, None]
    np.testing.assert_array_equal(back.simulate(u).y, system.simulate(u).y)


def test_every_registered_kind_is_covered(fits):
    """Each built-in structure kind is among what the fits return (branches on the lagged
    form are a user's choice, built above); a kind added later fails here until a fit or
    a test returns it."""
    seen = {c.form_.kind for m, _, _ in fits.values() for c in m.candidates_.values()}
    seen.add(_branched_lagged(fits)[1].kind)
    assert set(structure_kinds()) <= seen, sorted(set(structure_kinds()) - seen)


def test_branches_of_zero_weight_read_back(fits):
    linear = fits["state form, given order"][0].candidates_["linear"]
    n, m = linear.form_.n, linear.form_.m
    form, theta = add_branches(
        linear.form_, linear.theta_, ("tanh", "abs"), np.ones((n + m, 2)), W=0.0
    )
    back = TaylorSystem.from_dict(_system_dict(linear, form, theta))
    np.testing.assert_array_equal(back.theta, theta)


def _hysteretic(tmp_shape):
    from taylorid import MonomialLibrary, StateSpaceStructure
    from taylorid.structures import add_hysteresis

    lib = MonomialLibrary((1,)).build(2)
    F, G = np.array([[0.9, 0.1]]), np.array([[1.0, 0.0]])
    base = StateSpaceStructure(1, 1, 1, lib, lib, F, G, F != 0, G != 0)
    form, theta = add_hysteresis(base, base.pack(F, G), np.array([0.0, 0.2]), weight=0.5)
    theta = theta.copy()
    theta[form._obeta : form._obeta + 2] = tmp_shape
    return form, theta


@pytest.mark.parametrize(
    "shape",
    [(-135.0, 0.0), (-135.0, 25.0), (0.0, 40.0), (2.0, -30.0), (-300.0, 300.0)],
    ids=["vanishing", "vanishing, cosh = sinh", "cosh = sinh", "negative q", "at the clip"],
)
def test_a_hysteresis_at_its_degenerate_limits_reads_back(shape, tmp_path):
    """beta and gamma of 1e-59, or beta == |gamma| in floating point: the file holds the
    loop's shape as theta does, so the reader takes every value the fit can reach."""
    form, theta = _hysteretic(shape)
    system = TaylorSystem(
        form, theta, input_names=["u"], output_names=["y"], state_names=["x", "z"],
        time="discrete", dt=1.0,
    )  # fmt: skip
    back = TaylorSystem.from_dict(system.to_dict())
    np.testing.assert_array_equal(back.theta, theta)
    u = np.sin(np.arange(200) / 7.0)[:, None]
    np.testing.assert_array_equal(back.simulate(u).y, system.simulate(u).y)


def test_a_system_that_cannot_be_saved_cannot_be_built():
    """What the reader refuses, the constructor refuses, naming the field."""
    form, theta = _hysteretic((0.0, 0.0))
    theta = theta.copy()
    theta[0] = np.nan
    with pytest.raises(ModelFileError, match=r"could not be saved.*coef"):
        TaylorSystem(
            form, theta, input_names=["u"], output_names=["y"], state_names=["x", "z"],
            time="discrete", dt=1.0,
        )  # fmt: skip


# ----------------------------------------------------------------- the command line
def _cli(*args):
    proc = subprocess.run(
        [sys.executable, "-m", "taylorid.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return proc


@pytest.mark.parametrize("extra", [[], ["--lags", "2,2"]])
def test_what_the_cli_fit_writes_the_cli_simulate_reads(extra, tmp_path):
    """A short record, everything else automatic: the file fit writes reads back, and the
    CLI's simulation equals the API's on the loaded model, to the bit."""
    u, y = _record(700, 8)
    t = 0.1 * np.arange(700)
    rows = np.column_stack([t, u[:, 0], y[:, 0]])
    est, val = tmp_path / "est.csv", tmp_path / "val.csv"
    for path, part in ((est, rows[:400]), (val, rows[400:])):
        lines = "\n".join(",".join(repr(float(v)) for v in r) for r in part)
        path.write_text("t,force,pos\n" + lines + "\n")
    model_file = tmp_path / "m.json"
    _cli("fit", est, "-o", model_file, "-t", "t", "-u", "force", "-y", "pos", "--max-iter", "10",
         *extra)  # fmt: skip
    out = tmp_path / "sim.csv"
    _cli("simulate", model_file, val, "-o", out)  # the columns the file's provenance names
    model = load_model(model_file)
    w = model.min_init_window
    want = model.simulate(rows[400:, 1:2], y=rows[400:, 2:3], init_window=w).y
    got = np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2)
    np.testing.assert_array_equal(got[:, -1], want[:, 0])


# ------------------------------------------------------------------- older files
FORMAT2 = __import__("pathlib").Path(__file__).parent / "data" / "format2"


@pytest.mark.parametrize("name", sorted(p.stem for p in FORMAT2.glob("*-*.json")))
def test_format_2_files_of_the_last_version_load_and_predict_as_they_did(name):
    """Files written by the version before format 3 (`tests/data/format2`, one per structure
    its fits returned, with the predictions that version made on later data, from the
    fitted model and from the file read back): they load, and predict what that version's
    reader predicted, to the bit. A hysteresis' loop was stored as ``beta``, ``gamma`` in
    format 2, which read back to rounding (format 3 stores its shape as the fit holds it)."""
    import json

    data = json.loads((FORMAT2 / "expected.json").read_text())
    doc = json.loads((FORMAT2 / f"{name}.json").read_text())
    assert doc["version"] == 2 and doc["kind"] == "io"
    model = load_model(FORMAT2 / f"{name}.json")
    u, y = np.array(data["u"])[:, None], np.array(data["y"])[:, None]
    got = model.predict(u, y, init_window=10)[:, 0]
    np.testing.assert_array_equal(got, data["expected"][name]["loaded"])
    np.testing.assert_allclose(got, data["expected"][name]["prediction"], rtol=1e-7, atol=1e-9)
