"""Subspace identification, the Kalman smoother, stabilisation, d2c: against known LTI systems."""

import warnings

import numpy as np
import pytest
import scipy.linalg

from taylorid import DataError
from taylorid.dynamics import LinearStateSpace, StabilityWarning, d2c, kalman_smoother, stabilise
from taylorid.latent.subspace import n4sid, n4sid_orders


def _system(A, B, C, D):
    n, p = A.shape[0], C.shape[0]
    z = np.zeros
    return LinearStateSpace(A, B, C, D, z((n, n)), z((p, p)), z((n, p)), np.ones(n))


def _transfer(ss, z):
    """Frequency response C (zI - A)^-1 B + D at the points z (similarity invariant)."""
    n = ss.A.shape[0]
    return np.array([ss.C @ np.linalg.solve(zz * np.eye(n) - ss.A, ss.B) + ss.D for zz in z])


@pytest.fixture
def mimo():
    """A 4-state, 2-input, 2-output stable system."""
    A = np.array(
        [[0.9, 0.3, 0, 0], [-0.3, 0.9, 0, 0], [0, 0, 0.5, 0.0], [0, 0, 0.2, 0.7]], dtype=float
    )
    B = np.array([[1.0, 0], [0, 0.5], [0.3, 1.0], [0, 0.2]])
    C = np.array([[1.0, 0, 0.5, 0], [0, 0.4, 0, 1.0]])
    D = np.array([[0.1, 0], [0, 0.0]])
    return _system(A, B, C, D)


def test_n4sid_recovers_a_mimo_system(mimo, rng):
    u = rng.normal(size=(6000, 2))
    _, y = mimo.simulate(u)
    est = n4sid(u, y, 4, horizon=8)
    true_poles = np.sort_complex(np.linalg.eigvals(mimo.A))
    assert np.allclose(np.sort_complex(np.linalg.eigvals(est.A)), true_poles, atol=1e-6)
    z = np.exp(1j * np.linspace(0.05, 3.0, 25))
    assert np.max(np.abs(_transfer(est, z) - _transfer(mimo, z))) < 1e-6


def test_n4sid_order_from_the_singular_values_and_from_several_records(mimo, rng):
    us = [rng.normal(size=(3000, 2)) for _ in range(3)]
    ys = [mimo.simulate(u, x0=rng.normal(size=4))[1] for u in us]  # different initial states
    est = n4sid(us, ys, horizon=8)
    assert est.n_states == 4  # the gap after the 4th canonical correlation
    models = n4sid_orders(us, ys, [2, 4], horizon=8)
    _, y_hat = models[4].simulate(us[0])
    # several records are stacked, never joined: the 4th-order model reproduces them
    x0 = np.linalg.lstsq(
        np.vstack([models[4].C @ np.linalg.matrix_power(models[4].A, k) for k in range(40)]),
        (ys[0] - y_hat)[:40].reshape(-1),
        rcond=None,
    )[0]
    _, y_fit = models[4].simulate(us[0], x0)
    assert np.sqrt(np.mean((y_fit - ys[0]) ** 2)) < 1e-6 * np.std(ys[0])


def test_n4sid_with_noise_is_close(rng):
    ss = _system(np.array([[0.95, 0.1], [-0.1, 0.95]]), np.array([[1.0], [0.5]]),
                 np.array([[1.0, 0.0]]), np.zeros((1, 1)))  # fmt: skip
    u = rng.normal(size=(20000, 1))
    _, y = ss.simulate(u)
    est = n4sid(u, y + 0.05 * np.std(y) * rng.normal(size=y.shape), 2)
    poles = np.sort_complex(np.linalg.eigvals(est.A))
    assert np.allclose(poles, np.sort_complex(np.linalg.eigvals(ss.A)), atol=5e-3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"u": np.zeros((100, 1)), "y": np.zeros((99, 1))}, "100 input samples but 99"),
        ({"u": np.zeros((50, 1)), "y": np.zeros((50, 1))}, "too few for horizon 10"),
        ({"u": [np.zeros((500, 1))], "y": []}, "1 input records but 0 output"),
    ],
)
def test_n4sid_errors(kwargs, match):
    with pytest.raises(DataError, match=match):
        n4sid(kwargs["u"], kwargs["y"], 2)


def test_stabilise_reflects_unstable_eigenvalues_and_warns():
    ss = _system(np.array([[1.05, 0.2], [0.0, 0.5]]), np.ones((2, 1)), np.ones((1, 2)),
                 np.zeros((1, 1)))  # fmt: skip
    with pytest.warns(StabilityWarning, match=r"largest \|eigenvalue\| 1.05"):
        st = stabilise(ss)
    lam = np.sort(np.abs(np.linalg.eigvals(st.A)))
    assert np.allclose(lam, [0.5, 1 / 1.05]) and st.stabilised
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert stabilise(st) is st  # a stable model is left alone, silently


def test_kalman_smoother_beats_the_filter_free_run(rng):
    A = np.array([[0.98, 0.1], [-0.1, 0.98]])
    B, C, D = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    ss = LinearStateSpace(
        A, B, C, D, 1e-4 * np.eye(2), 1e-2 * np.eye(1), np.zeros((2, 1)), np.ones(2)
    )
    u = rng.normal(size=(3000, 1))
    x, y = ss.simulate(u, x0=np.array([3.0, -2.0]))
    xs = kalman_smoother(ss, u, y + 0.1 * rng.normal(size=y.shape))
    err = np.sqrt(np.mean((xs - x) ** 2, axis=0))
    assert np.all(err < 0.05 * np.std(x, axis=0))  # it also finds the unknown initial state


def test_d2c_inverts_zero_order_hold(rng):
    Ac = np.array([[0.0, 1.0], [-4.0, -0.4]])
    Bc = np.array([[0.0], [1.0]])
    dt = 0.05
    aug = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((1, 3))]]) * dt)
    ss = _system(aug[:2, :2], aug[:2, 2:], np.eye(2), np.zeros((2, 1)))
    A2, B2 = d2c(ss, dt)
    assert np.allclose(A2, Ac, atol=1e-10) and np.allclose(B2, Bc, atol=1e-10)
    neg = _system(np.array([[-0.5]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))
    with pytest.raises(DataError, match="negative real eigenvalue"):
        d2c(neg, dt)


def _output_error_reference(A, C, us, ys):
    """B, D by least squares on regressors simulated column by column (a plain loop)."""
    n, p, m = A.shape[0], C.shape[0], us[0].shape[1]
    rows, rhs = [], []
    for r, (u, y) in enumerate(zip(us, ys, strict=True)):
        cols = []
        for j in range(m):  # vec(B) column-major: B[i, j] at j n + i
            for i in range(n):
                x, out = np.zeros(n), np.zeros((len(u), p))
                for k in range(len(u)):
                    out[k] = C @ x
                    x = A @ x + np.eye(n)[i] * u[k, j]
                cols.append(out.reshape(-1))
        cols += [np.kron(u[:, j], np.eye(p)[q]) for j in range(m) for q in range(p)]
        for rr in range(len(us)):
            for i in range(n):
                x, out = np.eye(n)[i], np.zeros((len(u), p))
                for k in range(len(u)):
                    out[k] = C @ x if rr == r else 0.0
                    x = A @ x
                cols.append(out.reshape(-1))
        rows.append(np.column_stack(cols))
        rhs.append(y.reshape(-1))
    theta = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    B = theta[: n * m].reshape(m, n).T
    return B, theta[n * m : n * m + p * m].reshape(m, p).T


@pytest.mark.parametrize("radius", [0.6, 0.999])  # fast modes, and a lightly damped one
def test_output_error_b_d_by_spectra_equal_the_simulated_regressors(rng, radius):
    """The subspace step's B, D (Markov parameters convolved with the inputs by FFT)
    are the least-squares B, D on regressors simulated one column at a time."""
    from taylorid.latent.subspace import _input_spectra, _output_error_bd

    th = 0.3
    A = np.zeros((3, 3))
    A[:2, :2] = radius * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    A[2, 2] = -0.5
    C = rng.normal(size=(2, 3))
    us = [rng.normal(size=(700, 2)), rng.normal(size=(400, 2))]
    ys = [rng.normal(size=(700, 2)), rng.normal(size=(400, 2))]
    B, D = _output_error_bd(A, C, us, ys, _input_spectra(us))
    B0, D0 = _output_error_reference(A, C, us, ys)
    assert np.abs(B - B0).max() < 1e-10 * np.abs(B0).max()
    assert np.abs(D - D0).max() < 1e-10 * np.abs(D0).max()


def _hankel_reference(a, rows, cols):
    """Block Hankel matrix (rows * width, cols) built block row by block row."""
    return np.vstack([a[r : r + cols].T for r in range(rows)])


@pytest.mark.parametrize("noise", [0.05, 0.0])  # noise-free: the outputs' Hankel rank-deficient
def test_projection_from_one_qr_equals_the_three_regressions(mimo, rng, noise):
    """The projection's oblique part, CVA weights and singular values, read off one QR
    of the data, equal the textbook's three least-squares regressions (Yf on [Uf; Wp],
    Yf on Uf, Wp on Uf) on the Hankel matrices, over two records; with noise-free
    outputs too, whose past has the order's rank and is truncated alike."""
    from taylorid.latent.subspace import _inv_sqrt, projection

    i, m, p = 5, 2, 2
    us = [rng.normal(size=(900, m)), rng.normal(size=(600, m))]
    ys = [mimo.simulate(u)[1] + noise * rng.normal(size=(len(u), p)) for u in us]
    blocks = []
    for u, y in zip(us, ys, strict=True):
        j = len(u) - 2 * i + 1
        U, Y = _hankel_reference(u, 2 * i, j), _hankel_reference(y, 2 * i, j)
        blocks.append((U[: i * m], U[i * m :], Y[: i * p], Y[i * p :]))
    Up, Uf, Yp, Yf = (np.hstack([b[q] for b in blocks]) for q in range(4))
    Wp = np.vstack([Up, Yp])
    ncol = Wp.shape[1]
    Lw = np.linalg.lstsq(np.vstack([Uf, Wp]).T, Yf.T, rcond=None)[0][Uf.shape[0] :].T
    Ef = Yf.T - Uf.T @ np.linalg.lstsq(Uf.T, Yf.T, rcond=None)[0]
    Wr = Wp.T - Uf.T @ np.linalg.lstsq(Uf.T, Wp.T, rcond=None)[0]
    W1 = _inv_sqrt(Ef.T @ Ef / ncol)
    Rw = np.linalg.qr(Wr / np.sqrt(ncol), mode="r")
    Usv, sv, _ = np.linalg.svd(W1 @ Lw @ Rw.T, full_matrices=False)
    proj = projection(us, ys, i)
    assert np.abs(proj.Wp - Wp).max() == 0.0  # the same Hankel data
    assert np.abs(proj.Lw - Lw).max() < 1e-10 * np.abs(Lw).max()
    assert np.abs(proj.W1 - W1).max() < 1e-10 * np.abs(W1).max()
    assert np.abs(proj.sv - sv).max() < 1e-10
    # the order's singular subspace (without noise its correlations are all one, so
    # only the subspace is defined, not each vector)
    assert scipy.linalg.subspace_angles(proj.Usv[:, :4], Usv[:, :4]).max() < 1e-8
