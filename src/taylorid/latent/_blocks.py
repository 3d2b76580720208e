"""A block-structured start: the Wiener-Hammerstein model hidden in the linear model.

A Wiener-Hammerstein system is a static nonlinearity between two linear filters,
``y = G2(f(G1 u))``. Its best linear approximation is ``G1 G2`` times a gain, so
the linear model's poles and zeros are the two filters' together; which belong
to which is what the data must say. `wiener_hammerstein_start` tries every split
of the poles and zeros (complex pairs kept together, each filter proper), and for
each one fits the static polynomial by linear least squares: with the filters
fixed, ``y`` is linear in the polynomial's coefficients, ``y = sum_k a_k G2(v^k)``
with ``v = G1 u`` (the approach of Sjoberg and Schoukens's initialisation of
Wiener-Hammerstein models, 2012). The best split becomes a start of the Taylor
state form in the linear model's own coordinates:

    x[k+1] = A x[k] + B u[k] + b phi(v[k]),   v = w' x + d u,   y = s (C x + D u)

where ``v`` is the internal signal read off the state (the first filter's output
is a linear function of any minimal state of the cascade), ``b`` is where the
second filter's input enters (``C (qI - A)^-1 b`` is that filter's strictly proper
part), and ``phi`` is the polynomial less its linear term. ``phi(w' x + d u)`` is
a polynomial in ``[x, u]`` of the basis' own degrees, so it is exact in the
monomial basis and its coefficients come from one least-squares solve. The start
competes with the others of `taylor_start` on the held-out windows, so where the
plant is not a cascade it costs a few filterings and nothing more.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import scipy.signal as sig

from ..simulation._linear import LinearStateSpace

__all__ = ["CASCADE", "SPLITS_MAX", "wiener_hammerstein_start"]

#: The start's name among `taylor_start`'s.
CASCADE = "Wiener-Hammerstein split"

#: A zero farther from the origin than this is read as one at infinity (a delay): the
#: zeros of a nearly strictly proper model include a huge one that no filter should get.
FAR_ZERO = 1e2
#: The most pole and zero splits tried (each costs one filtering per polynomial degree) ...
SPLITS_MAX = 1024
#: ... on at most this many samples (the best split is then fitted on all the start reads).
SEARCH_SAMPLES = 20_000
#: The most states a split is sought for: beyond them the splits are too many to try, and
#: a cascade's two filters seldom need more.
MAX_CASCADE_STATES = 10


def wiener_hammerstein_start(
    form: Any, theta: np.ndarray, lin: LinearStateSpace, records: list, degrees: tuple[int, ...]
) -> tuple[np.ndarray, dict[str, Any]] | None:
    """The Wiener-Hammerstein start of ``form`` (holding ``lin`` in ``theta``), or None.

    ``records`` hold the scaled estimation inputs and outputs (``.u``, ``.y``);
    ``degrees`` the basis' nonlinear degrees. None where the start does not apply:
    more than one input or output, continuous time, extra terms, no degree above 1,
    or no split whose polynomial explains more than the linear model.

    Examples
    --------
    >>> import numpy as np, scipy.signal as sig
    >>> from types import SimpleNamespace
    >>> from taylorid.latent.subspace import n4sid
    >>> from taylorid.latent._taylor import state_space_bases
    >>> from taylorid.structures import StateSpaceStructure
    >>> u = np.random.default_rng(0).standard_normal(4000)
    >>> v = sig.lfilter([0.0, 0.5], [1.0, -0.5], u)         # the first filter
    >>> y = sig.lfilter([0.0, 0.3], [1.0, -0.7], np.tanh(v))  # the second, after tanh
    >>> lin = n4sid(u[:, None], y[:, None], 2, horizon=10)
    >>> lib_f, lib_g = state_space_bases(2, 1, (2, 3), True, (), True, False)
    >>> F = np.zeros((2, lib_f.n_output_features_)); G = np.zeros((1, lib_g.n_output_features_))
    >>> F[:, lib_f.linear_columns_] = np.hstack([lin.A, lin.B])
    >>> G[:, lib_g.linear_columns_] = np.hstack([lin.C, lin.D])
    >>> form = StateSpaceStructure(2, 1, 1, lib_f, lib_g, F, G, F == F, G == G)
    >>> rec = SimpleNamespace(u=u[:, None], y=y[:, None])
    >>> start, info = wiener_hammerstein_start(form, form.pack(F, G), lin, [rec], (2, 3))
    >>> info["poles_first"], info["explained"] > 0.9
    (1, True)
    """
    nonlinear = [k for k in degrees if k >= 2]
    if form.m != 1 or form.p != 1 or form.continuous or not nonlinear:
        return None
    if lin.n_states > MAX_CASCADE_STATES:
        return None
    if form.lib_f.terms_ or form.lib_g.terms_:
        return None
    us = [np.asarray(r.u, dtype=float)[:, 0] for r in records]
    ys = [np.asarray(r.y, dtype=float)[:, 0] for r in records]
    y = np.concatenate(ys)
    bias = form.lib_f.include_bias
    powers = ([0] if bias else []) + nonlinear
    runs = [lin.simulate(u[:, None]) for u in us]  # from rest, as the filters run
    x_lin = np.vstack([x for x, _ in runs])
    y_lin = np.concatenate([yl[:, 0] for _, yl in runs])
    cut = max(SEARCH_SAMPLES // len(us), 1)  # the search reads each record's first samples
    head = np.concatenate([yl[:cut, 0] for _, yl in runs])
    split = _best_split(lin, [u[:cut] for u in us], [y[:cut] for y in ys], head, powers)
    if split is None:
        return None
    n1, d1, n2, d2 = split
    e, gain1, a = _fit_split(us, ys, y_lin, powers, n1, d1, n2, d2)
    total, e_lin = float(y @ y), float(np.sum((y - y_lin) ** 2))
    s = a[0]  # y ~ s y_lin + G2sp(sum_k a_k v^k)
    if not (e < e_lin and np.isfinite(s) and abs(s) > 1e-12):
        return None
    # the internal signal as a readout of the linear model's state, and where f enters
    v = np.concatenate([gain1 * sig.lfilter(n1, d1, u) for u in us])
    Z = np.hstack([x_lin, np.concatenate(us)[:, None]])
    wd = np.linalg.lstsq(Z, v, rcond=None)[0]
    b = _entry(lin, n2, d2)
    coef = {k: c / s for k, c in zip(powers, a[1:], strict=True)}
    F, G = form.unpack(theta)
    F = F + _polynomial_columns(form, wd, b, coef)
    start = form.pack(F, s * G)
    info = {
        "poles_first": int(len(d1) - 1),
        "poles_second": int(len(d2) - 1),
        "explained": 1.0 - e / e_lin if e_lin > 0 else 0.0,
        "internal_signal": wd.tolist(),  # v = w' [x, u]: where a branch of f starts
        "rms_fraction": float(np.sqrt(e / total)) if total > 0 else 0.0,
    }
    return start, info


def _units(roots: np.ndarray) -> list[np.ndarray]:
    """Roots in groups that a real filter keeps together: each real one, each complex pair
    (a root beyond `FAR_ZERO` is dropped: it is at infinity)."""
    roots = roots[np.abs(roots) < FAR_ZERO]
    out, used = [], np.zeros(len(roots), dtype=bool)
    for i, r in enumerate(roots):
        if used[i]:
            continue
        used[i] = True
        if abs(r.imag) > 1e-9 * max(abs(r), 1.0):
            j = int(np.argmin(np.where(used, np.inf, np.abs(roots - np.conj(r)))))
            used[j] = True
            out.append(np.array([r, roots[j]]))
        else:
            out.append(np.array([r.real]))
    return out


def _poly(roots: list[np.ndarray]) -> np.ndarray:
    return np.real(np.poly(np.concatenate(roots))) if roots else np.ones(1)


def _filter(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``num / den`` in powers of ``q^-1``, the numerator padded to the denominator's
    length (a proper filter)."""
    return np.r_[np.zeros(len(den) - len(num)), num], den


def _splits(poles: list, zeros: list):
    """Every split of the pole and zero groups into two proper filters, the second with a
    pole (its strictly proper part carries the nonlinearity). A zero outside the unit
    circle may also go to neither: a model that is nearly strictly proper has spurious
    large zeros (its small direct term's), which neither filter has."""
    count = tried = 0
    for pm in itertools.product((0, 1), repeat=len(poles)):
        p1 = [g for g, k in zip(poles, pm, strict=True) if not k]
        p2 = [g for g, k in zip(poles, pm, strict=True) if k]
        if not p2:
            continue
        ways = [(0, 1, 2) if np.abs(g).min() > 1.0 else (0, 1) for g in zeros]
        for zm in itertools.product(*ways):
            tried += 1
            if tried > 8 * SPLITS_MAX:
                return
            z1 = [g for g, k in zip(zeros, zm, strict=True) if k == 0]
            z2 = [g for g, k in zip(zeros, zm, strict=True) if k == 1]
            if sum(map(len, z1)) > sum(map(len, p1)) or sum(map(len, z2)) > sum(map(len, p2)):
                continue
            count += 1
            if count > SPLITS_MAX:
                return
            yield _filter(_poly(z1), _poly(p1)), _filter(_poly(z2), _poly(p2))


def _best_split(lin: LinearStateSpace, us: list, ys: list, y_lin: np.ndarray, powers: list[int]):
    """The filters ``(n1, d1, n2, d2)`` of the split whose least squares (`_fit_split`)
    leaves the smallest residual, or None; ``y_lin`` is the linear model's output on
    ``us`` from rest."""
    zeros, poles, _ = sig.ss2zpk(lin.A, lin.B, lin.C, lin.D)
    best, filters = np.inf, None
    for (n1, d1), (n2, d2) in _splits(_units(poles), _units(zeros)):
        e = _fit_split(us, ys, y_lin, powers, n1, d1, n2, d2)[0]
        if e < best:
            best, filters = e, (n1, d1, n2, d2)
    return filters


def _fit_split(us, ys, y_lin, powers, n1, d1, n2, d2) -> tuple[float, float, np.ndarray]:
    """Least squares ``y ~ s y_lin + sum_k a_k G2sp(v^k)``, ``v = G1 u`` at unit deviation
    and ``G2sp`` the second filter's strictly proper part: the residual, the first
    filter's gain to unit deviation and the coefficients (``s`` first, then those of
    ``powers``); an infinite residual where the split is degenerate."""
    y = np.concatenate(ys)
    vs = [sig.lfilter(n1, d1, u) for u in us]
    sd = float(np.std(np.concatenate(vs)))
    if not sd > 0:
        return np.inf, 1.0, np.zeros(1 + len(powers))
    vs = [v / sd for v in vs]
    sp = n2 - (n2[0] / d2[0]) * d2
    cols = [y_lin] + [np.concatenate([sig.lfilter(sp, d2, v**k) for v in vs]) for k in powers]
    R = np.column_stack(cols)
    scale = np.sqrt(np.mean(R**2, axis=0))
    if not np.all(np.isfinite(scale)) or np.any(scale == 0):
        return np.inf, 1.0, np.zeros(1 + len(powers))
    c = np.linalg.lstsq(R / scale, y, rcond=None)[0] / scale
    return float(np.sum((y - R @ c) ** 2)), 1.0 / sd, c


def _entry(lin: LinearStateSpace, num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """``b`` with ``C (qI - A)^-1 b`` the strictly proper part of ``num / den``: least
    squares on its first ``3 n`` Markov parameters."""
    n = lin.n_states
    k = 3 * n
    impulse = np.zeros(k + 1)
    impulse[0] = 1.0
    h = sig.lfilter(num - (num[0] / den[0]) * den, den, impulse)[1:]
    obs = np.empty((k, n))
    row = lin.C[0].copy()
    for i in range(k):
        obs[i] = row
        row = row @ lin.A
    return np.linalg.lstsq(obs, h, rcond=None)[0]


def _polynomial_columns(form: Any, wd: np.ndarray, b: np.ndarray, coef: dict) -> np.ndarray:
    """``b phi(w' x + d u)`` in ``form``'s state basis: ``phi`` (``coef``: power to
    coefficient, no linear term) is a polynomial of the basis' degrees in ``[x, u]``, so
    least squares on points spread over the unit ball gives it to rounding."""
    lib = form.lib_f
    L = lib.n_output_features_
    z = np.random.default_rng(0).standard_normal((4 * L + 16, form.n + form.m))
    v = z @ wd
    phi = sum(c * v**k for k, c in coef.items())
    Phi = lib.transform(z)
    scale = np.sqrt(np.mean(Phi**2, axis=0))
    coefs = np.linalg.lstsq(Phi / scale, phi, rcond=None)[0] / scale
    coefs[lib.linear_columns_] = 0.0  # phi has none; rounding's only
    return np.outer(b, coefs)
