"""The structure contract, run through every path by a structure defined here.

`InputSaturation` is not one of the package's: ``x+ = a x + b tanh(c u)``, ``y = x``,
with the saturation's sharpness ``c`` a parameter inside the nonlinearity (no Taylor
row can hold it). Registered as a user would, it goes through the fit (refining a
given system), the model file, the equations (text, LaTeX, Python, C), the
linearisation, the k-step predictor and the NumPy path of the simulation kernel,
without any module asking for its class. The registry's refusals are checked too.
"""

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

import taylorid as ti
from taylorid import ModelFileError, MonomialLibrary, TaylorIOModel, TaylorSystem, Term
from taylorid.simulation import kernel_applies, simulate_windows
from taylorid.structures import CONTRACT, register_structure, structure_kinds


@dataclass
class InputSaturation:
    """``x+ = a x + b tanh(c u)``, ``y = x``: one state, one input, one output."""

    kind: ClassVar[str] = "test-input-saturation"
    has_hysteresis: ClassVar[bool] = False
    branch_kinds: ClassVar[tuple] = ()
    n: int = 1
    m: int = 1
    p: int = 1
    n_params: int = 3
    continuous: bool = False

    def split(self, theta):
        return theta, theta

    def evaluate(self, x, S, u, th, _th=None):
        a, b, c = th[:3]
        t = np.tanh(c * u[:, 0])
        y = x[:, :1].copy()
        xn = a * x + b * t[:, None]
        if S is None:
            return y, None, xn, None
        dy = S[:, :1, :].copy()
        Sn = a * S
        Sn[:, 0, 0] += x[:, 0]
        Sn[:, 0, 1] += t
        Sn[:, 0, 2] += b * u[:, 0] * (1 - t * t)
        return y, dy, xn, Sn

    def rate(self, x, u, theta):
        return self.evaluate(x, None, u, theta)[2]

    def output(self, x, u, theta):
        return x[:, :1].copy()

    def jacobians(self, x, u, theta):
        a, b, c = theta[:3]
        B = len(x)
        t = np.tanh(c * u[:, 0])
        fx = np.full((B, 1, 1), a)
        fu = (b * c * (1 - t * t)).reshape(B, 1, 1)
        return fx, fu, np.ones((B, 1, 1)), np.zeros((B, 1, 1))

    def to_dict(self, theta):
        return {"a": float(theta[0]), "b": float(theta[1]), "c": float(theta[2])}

    @classmethod
    def from_dict(cls, r, frame):
        if (frame["n"], frame["m"], frame["p"]) != (1, 1, 1) or frame["continuous"]:
            raise r.fail("kind", "is a discrete map of one state, one input, one output.")
        return cls(), np.array([r.number("a"), r.number("b"), r.number("c", positive=True)])

    def run_start(self, init_window):
        return 0

    def min_init_window(self):
        return 1

    def measured_state(self, U, Y, w):
        return None

    def kernel(self):
        return None  # no compiled program: the NumPy path

    def linear_states(self):
        return 1

    def state_names(self, ys, us):
        return ["x1"]

    def _bases(self, theta):
        lib_f = MonomialLibrary((1,), False, [Term("tanh", 1, 1.0 / theta[2])]).build(2)
        return lib_f, MonomialLibrary((1,)).build(1)

    def feature_names(self, states, us, ys):
        lib_f, lib_g = self._bases(np.array([1.0, 1.0, 1.0]))
        return lib_f.get_feature_names(states + us), lib_g.get_feature_names(states)

    def coefficient_matrices(self, theta):
        return np.array([[theta[0], 0.0, theta[1]]]), np.array([[1.0]])

    def equation_rows(self, theta):
        lib_f, lib_g = self._bases(theta)
        F, G = self.coefficient_matrices(theta)
        return [("state", F[0], lib_f, 0), ("output", G[0], lib_g, 1)]


TRUE = np.array([0.8, 0.5, 2.0])


@pytest.fixture(scope="module")
def registered():
    register_structure(InputSaturation.kind, InputSaturation)
    yield InputSaturation
    ti.unregister_structure(InputSaturation.kind)


def _record(K, seed):
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(K, 1))
    x, y = 0.0, np.empty((K, 1))
    for k in range(K):
        y[k] = x
        x = TRUE[0] * x + TRUE[1] * np.tanh(TRUE[2] * u[k, 0])
    return u, y + 1e-3 * rng.normal(size=y.shape)


def _system(theta):
    return TaylorSystem(
        InputSaturation(), np.asarray(theta, float), input_names=["u"], output_names=["y"],
        state_names=["x1"], time="discrete", dt=1.0,
    )  # fmt: skip


@pytest.fixture(scope="module")
def fitted(registered):
    u, y = _record(2500, 0)
    start = _system([0.5, 0.2, 1.0])
    model = TaylorIOModel(max_iter=40).fit(u[:2000], y[:2000], init_system=start)
    return model, u[2000:], y[2000:]


def test_a_given_system_of_a_users_structure_is_refined(fitted):
    """The fit refines the given structure by simulation error: a, b, c recovered to 2 %,
    c from inside the nonlinearity (exact gradients through tanh)."""
    model, u, y = fitted
    assert model.form_.kind == "test-input-saturation"
    np.testing.assert_allclose(model.theta_, TRUE, rtol=0.02)
    assert (
        model.diagnostics_["initialisation"]["chosen"] == "the given test-input-saturation system"
    )
    assert list(model.candidates_) == ["given"]
    sim = model.predict(u, y, init_window=5)
    assert np.sqrt(np.mean((sim[5:] - y[5:]) ** 2)) < 5e-3


def test_its_file_reads_back_and_simulates_to_the_bit(fitted, tmp_path):
    model, u, y = fitted
    ti.save_model(model, tmp_path / "toy.json")
    back = ti.load_model(tmp_path / "toy.json")
    assert back.form_.kind == model.form_.kind
    np.testing.assert_array_equal(back.theta_, model.theta_)
    np.testing.assert_array_equal(
        back.predict(u, y, init_window=5), model.predict(u, y, init_window=5)
    )


def test_a_file_of_an_unregistered_kind_is_refused_naming_it(fitted, tmp_path):
    model, _, _ = fitted
    ti.save_model(model, tmp_path / "toy.json")
    ti.unregister_structure(InputSaturation.kind)
    try:
        with pytest.raises(ModelFileError, match=r"'model.system.structure.kind' must be one of"):
            ti.load_model(tmp_path / "toy.json")
    finally:
        register_structure(InputSaturation.kind, InputSaturation)


def test_its_equations_and_exports_agree_with_the_system(fitted):
    model, _, _ = fitted
    system = model.system_
    text = system.equations("text")
    assert text.startswith("x1[k+1] = ") and "tanh(u~" in text
    assert "tanh" in system.equations("latex")
    ns: dict = {}
    exec(system.equations("python"), ns)
    x, uu = np.array([0.3]), np.array([0.7])
    np.testing.assert_allclose(ns["f"](0, x, uu), system.f(0, x, uu), rtol=1e-12)
    np.testing.assert_allclose(ns["g"](0, x, uu), system.g(0, x, uu), rtol=1e-12)
    assert "tanh(" in system.equations("c")


def test_linearisation_and_k_step_prediction_take_it(fitted):
    model, u, y = fitted
    a, b, c = model.theta_
    lin = model.system_.linearize(x0=[0.0], u0=[0.0])
    np.testing.assert_allclose(lin.A, [[a]], rtol=1e-12)
    np.testing.assert_allclose(lin.B, [[b * c]], rtol=1e-12)
    one = model.predict(u, y, init_window=5, horizon=1)
    assert np.sqrt(np.mean((one[5:] - y[5:]) ** 2)) < 5e-3


def test_the_numpy_path_runs_it_with_exact_sensitivities(registered):
    form, theta = InputSaturation(), TRUE.copy()
    assert not kernel_applies(form)
    u = np.sin(np.arange(60) / 4.0)[None, :, None]
    y, dy, _ = simulate_windows(form, theta, np.zeros((1, 1)), u, sensitivities=True)
    x, want = 0.0, []
    for k in range(60):
        want.append(x)
        x = theta[0] * x + theta[1] * np.tanh(theta[2] * u[0, k, 0])
    np.testing.assert_allclose(y[0, :, 0], want, rtol=1e-14)
    e = 1e-6
    for j in range(3):
        d = np.zeros(3)
        d[j] = e
        hi = simulate_windows(form, theta + d, np.zeros((1, 1)), u)[0]
        lo = simulate_windows(form, theta - d, np.zeros((1, 1)), u)[0]
        np.testing.assert_allclose(dy[0, :, 0, j], (hi - lo)[0, :, 0] / (2 * e), atol=1e-7)


class _Incomplete:
    kind = "test-incomplete"

    def split(self, theta):
        return theta, theta


@pytest.mark.parametrize(
    ("kind", "cls", "error", "message"),
    [
        ("lagged", InputSaturation, ValueError, "is built in; pass replace=True"),
        ("test-incomplete", _Incomplete, TypeError, "lacks evaluate, rate"),
        ("test-other-name", InputSaturation, ValueError, "declares kind"),
        ("no spaces", InputSaturation, ValueError, "letters, digits and '-'"),
        ("test-not-a-class", InputSaturation(), TypeError, "takes a class"),
    ],
)
def test_hostile_registrations_are_refused(kind, cls, error, message):
    before = dict(structure_kinds())
    with pytest.raises(error, match=message):
        register_structure(kind, cls)
    assert structure_kinds() == before
    with pytest.raises(ValueError, match="built in"):
        ti.unregister_structure("state-space")


def test_every_built_in_structure_keeps_the_contract():
    for kind, cls in structure_kinds().items():
        assert cls.kind == kind
        assert all(callable(getattr(cls, name)) for name in CONTRACT), kind
