"""Pruning (`taylorid.latent._prune`): the surgeon's arithmetic, the structures without the
pruned terms, and a fit whose negligible terms go while its accuracy stays."""

import warnings

import numpy as np
import pytest

from taylorid import MonomialLibrary, TaylorIOModel, load_model, metrics
from taylorid.dynamics import LaggedStructure, StateSpaceStructure
from taylorid.latent._prune import drop_parameters, prunable_groups, surgeon
from taylorid.simulation._windows import simulate_windows
from taylorid.structures import add_branches, add_hysteresis


def test_the_surgeon_is_the_least_squares_refit_without_the_removed_terms():
    # on a quadratic cost the surgeon's greedy steps are exact: the cost's rise and the
    # compensated parameters are those of least squares refitted without the groups
    rng = np.random.default_rng(0)
    J = rng.normal(size=(300, 8)) * np.logspace(0, 3, 8)  # badly scaled columns
    r = rng.normal(size=300)
    theta = np.linalg.lstsq(J, r, rcond=None)[0]
    groups = [np.array([0]), np.array([3]), np.array([5, 6])]
    removed, compensated, rise = surgeon(J.T @ J, theta, groups, np.inf)
    assert sorted(removed) == [0, 1, 2]
    gone = np.concatenate([groups[k] for k in removed])
    keep = np.setdiff1d(np.arange(8), gone)
    refit = np.linalg.lstsq(J[:, keep], r, rcond=None)[0]
    cost = lambda t: float(np.sum((J @ t - r) ** 2))  # noqa: E731
    full = np.zeros(8)
    full[keep] = refit
    assert rise == pytest.approx(cost(full) - cost(theta), rel=1e-4)
    np.testing.assert_allclose(compensated[keep], refit, rtol=1e-4, atol=1e-9)
    assert np.all(compensated[gone] == 0.0)


def test_the_surgeon_stops_at_its_budget_cheapest_first():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(200, 4))
    r = J @ np.array([1.0, 0.01, 0.1, 2.0]) + 0.01 * rng.normal(size=200)
    theta = np.linalg.lstsq(J, r, rcond=None)[0]
    groups = [np.array([k]) for k in range(4)]
    removed, _, rise = surgeon(J.T @ J, theta, groups, 0.05)  # 1e-4 * 200 is the cheapest
    assert removed == [1] and 0 < rise <= 0.05


def _state_form(rng):
    lib = MonomialLibrary((1, 2, 3), include_bias=True).build(3)  # over [x1, x2, u]
    L = lib.n_output_features_
    F = np.zeros((2, L))
    F[:, 1:4] = [[0.7, 0.2, 0.1], [-0.2, 0.6, 0.3]]
    F[:, 4:] = 0.02 * rng.normal(size=(2, L - 4))
    G = np.zeros((1, L))
    G[0, 1] = 1.0
    return StateSpaceStructure(2, 1, 1, lib, lib, F, G, np.ones(F.shape, bool), G != 0), F, G


def _forms():
    rng = np.random.default_rng(2)
    plain, F, G = _state_form(rng)
    V = rng.normal(size=(3, 2))
    yield "state space", plain, plain.pack(F, G)
    branched = add_branches(plain, plain.pack(F, G), ("tanh", "tanh"), V, W=0.05)
    yield "branched", *branched
    yield "hysteretic", *add_hysteresis(*branched, np.array([0.0, 1.0, 0.2]), 0.05, 0.5, 0.1)
    lib = MonomialLibrary((1, 2)).build(3)  # over [y[k-1], y[k-2], u[k-1]]
    Theta = np.r_[[0.9, -0.2, 0.1], 0.02 * rng.normal(size=lib.n_output_features_ - 3)][None]
    lagged = LaggedStructure(2, 1, 1, 1, lib, Theta, np.ones(Theta.shape, bool), False)
    yield "lagged", lagged, lagged.pack(Theta)
    yield "branched lagged", *add_branches(lagged, lagged.pack(Theta), ("tanh",), V[:, :1], W=0.05)


@pytest.mark.parametrize("case", list(_forms()), ids=lambda c: c[0])
def test_a_structure_without_its_pruned_terms_is_the_model_with_them_at_zero(case):
    _, form, theta = case
    groups = prunable_groups(form)
    assert groups
    rng = np.random.default_rng(3)
    gone = [
        groups[k] for k in rng.choice(len(groups), size=max(1, len(groups) // 2), replace=False)
    ]
    if getattr(form, "r", 0):  # and one whole branch
        gone.append(groups[-1])
    drop = np.concatenate(gone)
    zeroed = theta.copy()
    zeroed[drop] = 0.0
    pruned, rest, keep = drop_parameters(form, zeroed, drop)
    assert pruned.n_params == int(keep.sum()) == len(rest) and np.all(rest == zeroed[keep])
    branches = getattr(form, "r", 0) - getattr(pruned, "r", 0)
    assert branches == (1 if getattr(form, "r", 0) else 0)  # the branch went, not its weights
    assert len(prunable_groups(pruned)) == len(groups) - len(gone)
    u = rng.normal(size=(1, 60, 1))
    x0 = 0.1 * rng.normal(size=(1, form.n))
    y0 = simulate_windows(form, zeroed, x0, u)[0]
    y1 = simulate_windows(pruned, rest, x0, u)[0]
    np.testing.assert_allclose(y1, y0, rtol=1e-12, atol=1e-14)


def _cubic_oscillator(K: int, seed: int = 0):
    """The docstring's plant: a lightly damped pair with a cubic in x1 (no quadratic)."""
    rng = np.random.default_rng(seed)
    u = 0.3 * rng.normal(size=(K, 1))
    x, y = np.zeros(2), np.empty(K)
    for k in range(K):
        y[k] = x[0] + 0.002 * rng.normal()
        x = np.array(
            [0.8 * x[0] + 0.3 * x[1], -0.3 * x[0] + 0.8 * x[1] + u[k, 0] - 0.1 * x[0] ** 3]
        )
    return u, y


@pytest.fixture(scope="module")
def pruned_fit():
    u, y = _cubic_oscillator(4000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel(n_states=2, branches=None, hysteresis=False).fit(u[:3000], y[:3000])
    return model, u, y


def test_a_cubic_plant_loses_its_quadratic_terms_and_none_of_its_accuracy(pruned_fit):
    model, u, y = pruned_fit
    prune = model.diagnostics_["pruning"]
    assert prune["kept"], prune
    chosen = model.diagnostics_["selection"]["chosen"]
    assert chosen.startswith("taylor, pruned to") and model.candidates_[chosen] is model
    full = model.candidates_["taylor"]
    assert model.form_.n_params <= 0.6 * full.form_.n_params  # measured: 23 of 44
    degree = model.form_.lib_f.powers_.sum(axis=1)
    assert int(model.form_.free_f[:, degree == 2].sum()) <= 2  # measured: none of 12 left

    def later(m):
        sim = m.predict(u[3000:], y[3000:], init_window=10)
        return float(metrics.nrmse(y[3010:, None], sim[10:])[0])

    assert later(model) <= 1.05 * later(full)  # measured: 0.00613 against 0.00615
    assert model.diagnostics_["held_out_mse"] <= 1.01 * full.diagnostics_["held_out_mse"]
    assert model.equations().count("^2") < full.equations().count("^2")


def test_a_pruned_model_file_keeps_its_terms_fixed_at_zero(pruned_fit, tmp_path):
    model, u, y = pruned_fit
    model.save(tmp_path / "m.json")
    back = load_model(tmp_path / "m.json")
    assert back.form_.n_params == model.form_.n_params
    np.testing.assert_array_equal(back.form_.free_f, model.form_.free_f)
    np.testing.assert_allclose(
        back.predict(u[3000:], y[3000:], init_window=10),
        model.predict(u[3000:], y[3000:], init_window=10),
        rtol=1e-12,
        atol=1e-12,
    )


def test_prune_false_returns_the_unpruned_winner():
    u, y = _cubic_oscillator(1500)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel(
            n_states=2, degrees=(1, 3), branches=None, hysteresis=False, prune=False, max_iter=20
        ).fit(u, y)
    assert model.diagnostics_["pruning"]["reason"] == "prune=False"
    assert not any("pruned" in k for k in model.candidates_)


def test_prune_must_be_a_bool():
    from taylorid.exceptions import DataError

    with pytest.raises(DataError, match="prune must be True or False, got 'yes'"):
        TaylorIOModel(prune="yes").fit(np.zeros((100, 1)), np.zeros(100))


def test_named_extra_terms_and_the_linear_part_are_never_pruned():
    from taylorid import Term

    lib = MonomialLibrary((1, 2), include_bias=True, extra_terms=[Term("tanh", 1, 0.1)]).build(3)
    L = lib.n_output_features_  # 1 + 3 + 6 monomials, then the tanh
    F = np.zeros((2, L))
    form = StateSpaceStructure(
        2, 1, 1, lib, lib, F, np.zeros((1, L)), F == 0, np.zeros((1, L)) == 0
    )
    idx = np.concatenate(prunable_groups(form))
    nf = len(form._cf)  # the state equation's entries first, then the output's
    for cols in (form._cf[idx[idx < nf]], form._cg[idx[idx >= nf] - nf]):
        assert sorted(set(cols.tolist())) == list(range(4, 10))  # the six quadratics


def test_a_lagged_model_file_still_needs_its_free_mask(tmp_path):
    # the state form's masks may be absent (files before them); the lagged form's never were
    import json

    from taylorid.exceptions import ModelFileError

    u, y = _cubic_oscillator(400)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TaylorIOModel(structure="lagged", lags=(2, 2), degrees=(1, 2), branches=None,
                              max_iter=3).fit(u, y)  # fmt: skip
    model.save(tmp_path / "lag.json")
    doc = json.loads((tmp_path / "lag.json").read_text())
    del doc["model"]["system"]["structure"]["free"]
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(ModelFileError, match="field 'model.system.structure.free' is missing"):
        load_model(tmp_path / "bad.json")
