"""The Numba source of the step kernel (imported only where Numba is installed).

`_run_lagged` does the same for the lagged form (`LaggedStructure`, with tanh
branches too): the regressors from the lag window and ``u[k]``, the output and its
sensitivity, the window's shift, term by term as the NumPy path. (Gathered as the
state kernel's are, its sums moved the lagged class tests' refinements past their
thresholds: measured, and kept term by term.)

Two compiled functions run every window of a `StateSpaceStructure` over its
samples, `_run_discrete` and `_run_continuous`. Numba compiles each on its first call,
about 35 s apiece; one function for both compiles in 64 s, which a discrete-time fit
would pay for RK4 code it never runs. Each computes the monomial bases and their
Jacobians from a table of powers, the output ``G psi`` with its sensitivity
``g_x S + g_theta``, the state update ``F phi`` (discrete) or four RK4 stages of it
per substep (continuous, input held), with the sensitivity ``f_x S + f_theta``, and
the state clip of `taylorid.dynamics.simulation.clip_states`. Windows are independent, so they
run in parallel (``prange``). The arithmetic is the NumPy path's, except that a
sensitivity's sums come in another order (the step's Jacobian in the state gathered
first, then one product with ``S``): the two agree to rounding.
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np

from ._loop import loop_steps

__all__ = ["build"]


@nb.njit(cache=True, nogil=True)
def _support(E):  # pragma: no cover (compiled)
    """Each monomial's variables with a nonzero power, in order: ``(index, power, count)``
    tables (L, K), (L, K), (L,), K the most any monomial has."""
    L, d = E.shape
    K = 1
    for lcol in range(L):
        c = 0
        for j in range(d):
            c += E[lcol, j] != 0
        K = max(K, c)
    sj, se, ns = np.zeros((L, K), np.int64), np.zeros((L, K), np.int64), np.zeros(L, np.int64)
    for lcol in range(L):
        c = 0
        for j in range(d):
            if E[lcol, j] != 0:
                sj[lcol, c], se[lcol, c] = j, E[lcol, j]
                c += 1
        ns[lcol] = c
    return sj, se, ns


@nb.njit(cache=True, nogil=True)
def _columns(E, nx):  # pragma: no cover (compiled)
    """For each of the first ``nx`` variables, the monomials with a nonzero power of it, in
    order: ``(index (nx, L), count (nx,))``."""
    L = E.shape[0]
    cj, cn = np.zeros((max(nx, 1), max(L, 1)), np.int64), np.zeros(max(nx, 1), np.int64)
    for j in range(nx):
        for lcol in range(L):
            if E[lcol, j] != 0:
                cj[j, cn[j]] = lcol
                cn[j] += 1
    return cj, cn


@nb.njit(cache=True, nogil=True, inline="always")
def _basis(z, sup, pw, phi, dphi, nx, jac):  # pragma: no cover (compiled)
    """Monomials ``prod z_j^E_lj`` into ``phi`` and, with ``jac``, d/dz_j (j < nx) into dphi,
    over each monomial's support ``sup`` (`_support`): the factors ``z_j^0 = 1`` that the
    full product has are exact, so leaving them out gives the same products to the bit."""
    sj, se, ns = sup[0], sup[1], sup[2]
    d = z.shape[0]
    top = pw.shape[1] - 1
    for j in range(d):
        pw[j, 0] = 1.0
        for e in range(1, top + 1):
            pw[j, e] = pw[j, e - 1] * z[j]
    for lcol in range(ns.shape[0]):
        c = ns[lcol]
        v = 1.0
        for t in range(c):
            v *= pw[sj[lcol, t], se[lcol, t]]
        phi[lcol] = v
        if jac:
            for j in range(nx):
                dphi[lcol, j] = 0.0
            for t in range(c):
                j = sj[lcol, t]
                if j >= nx:
                    break  # in order: the rest are inputs, not differentiated
                e = se[lcol, t]
                w = e * pw[j, e - 1]
                for t2 in range(c):
                    if t2 != t:
                        w *= pw[sj[lcol, t2], se[lcol, t2]]
                dphi[lcol, j] = w


@nb.njit(cache=True, nogil=True, inline="always")
def _map(M, phi, dphi, jac, out, A, sup):  # pragma: no cover (compiled)
    """``out = M phi`` and, with ``jac``, ``A = M dphi``: a map and its Jacobian in ``z``,
    ``A[i, j]`` summed over the monomials that hold ``z_j`` (`_columns`, in ``sup``): the
    others' terms are exact zeros, so the sums are the same (where ``M`` is finite)."""
    rows, L = M.shape
    n = dphi.shape[1]
    cj, cn = sup[3], sup[4]
    for i in range(rows):
        acc = 0.0
        for c in range(L):
            acc += M[i, c] * phi[c]
        out[i] = acc
        if jac:
            for j in range(n):
                mx = 0.0
                for t in range(cn[j]):
                    c = cj[j, t]
                    mx += M[i, c] * dphi[c, j]
                A[i, j] = mx


@nb.njit(cache=True, nogil=True, inline="always")
def _times(A, S, out):  # pragma: no cover (compiled)
    """``out = A S``: the chain rule through the state's Jacobian ``A`` (rows of ``S`` where
    ``A`` is zero are skipped)."""
    rows, n = A.shape
    P = S.shape[1]
    for i in range(rows):
        started = False
        for j in range(n):
            c = A[i, j]
            if c != 0.0:
                if started:
                    for q in range(P):
                        out[i, q] += c * S[j, q]
                else:  # the first term written, not added to zeros (the same sums)
                    for q in range(P):
                        out[i, q] = c * S[j, q]
                    started = True
        if not started:
            for q in range(P):
                out[i, q] = 0.0


@nb.njit(cache=True, nogil=True, inline="always")
def _rate(x, uk, S, F, sf, rf, cf, jac, param_jac, v, dv, z, pw, phi, dphi, br, A, hb, db,
          smap, hy, discrete):  # fmt: skip  # pragma: no cover
    """``v = F phi([x, u]) + W h(V'[x, u] + b)`` (+ the hysteresis ``eta`` in the last
    state's row) and, with ``jac``, its sensitivity ``dv = f_x S (+ f_theta)``, ``f_x``
    gathered in ``A`` first so that ``S`` is multiplied once; ``br`` is ``(W, V, b, offset
    of W, of V, of b, kinds)`` (`_activation`), ``hy`` ``(on, c, beta, gamma, offset of
    c, of beta)`` (`HystereticStructure`)."""
    n, m = x.shape[0], uk.shape[0]
    for j in range(n):
        z[j] = x[j]
    for j in range(m):
        z[n + j] = uk[j]
    _basis(z, sf, pw, phi, dphi, n, jac)
    _map(F, phi, dphi, jac, v, A, sf)
    _branches(z, smap, br, jac, v, A, hb, db)  # `BranchedStructure`'s
    on, hc, beta, gamma, oc, obeta = hy
    d_v, d_a, drive, sz = 0.0, 0.0, 0.0, 0.0
    if on:  # the hysteresis, term by term as `HystereticStructure.eta`
        d_v, d_a, drive, sz = _hysteresis(x, z, jac, v, A, hc, beta, gamma, discrete)
    if not jac:
        return
    _times(A, S, dv)
    if param_jac:
        for k in range(rf.shape[0]):
            dv[rf[k], k] += phi[cf[k]]
        _branch_params(z, br, hb, db, dv)
        if on:
            for j in range(z.shape[0]):
                dv[n - 1, oc + j] += d_v * z[j]
            d_b, d_g = d_a * abs(drive), d_a * drive * sz  # in beta, gamma; theta holds (p, q)
            dv[n - 1, obeta] += d_b * beta + d_g * gamma
            dv[n - 1, obeta + 1] += d_b * gamma + d_g * beta


@nb.njit(cache=True, nogil=True, inline="always")
def _activation(z, Vb, bb, kb, k):  # pragma: no cover (compiled)
    """Branch ``k``'s ``h = kind(V_k'z + b_k)`` and its slope: ``tanh`` (``kb[k] == 0``,
    slope ``1 - h^2``) or ``softplus`` (1: ``log(1 + e^a)``, slope the logistic)."""
    a = bb[k]
    for j in range(z.shape[0]):
        a += z[j] * Vb[j, k]
    if kb[k] == 1:
        return max(a, 0.0) + np.log1p(np.exp(-abs(a))), 0.5 * (1.0 + np.tanh(0.5 * a))
    hk = np.tanh(a)
    return hk, 1.0 - hk * hk


@nb.njit(cache=True, nogil=True, inline="always")
def _branches(z, smap, br, jac, v, A, hb, db):  # pragma: no cover (compiled)
    """``v += W tanh(V'z + b)`` and, with ``jac``, the branches' ``W diag(h') V'`` into the
    Jacobian ``A`` (as `_BranchTerms._add_branches`): ``z_j`` is the state's entry
    ``smap[j]``, or an input where that is negative; ``h`` and ``h'`` are kept in ``hb``,
    ``db`` for `_branch_params`."""
    Wb, Vb, bb, kb = br[0], br[1], br[2], br[6]
    r, rows, nz = bb.shape[0], v.shape[0], z.shape[0]
    for k in range(r):
        hk, dk = _activation(z, Vb, bb, kb, k)
        hb[k], db[k] = hk, dk
        for i in range(rows):
            v[i] += Wb[i, k] * hk
            if jac:
                c = Wb[i, k] * dk
                for j in range(nz):
                    if smap[j] >= 0:
                        A[i, smap[j]] += c * Vb[j, k]


@nb.njit(cache=True, nogil=True, inline="always")
def _branch_params(z, br, hb, db, dv):  # pragma: no cover (compiled)
    """The branches' own sensitivities (in ``W``, ``V``, ``b``) added to ``dv``."""
    Wb, oW, oV, ob = br[0], br[3], br[4], br[5]
    r, rows, nz = hb.shape[0], dv.shape[0], z.shape[0]
    for k in range(r):
        for i in range(rows):
            c = Wb[i, k] * db[k]
            dv[i, oW + i * r + k] += hb[k]
            for j in range(nz):
                dv[i, oV + j * r + k] += c * z[j]
            dv[i, ob + k] += c


@nb.njit(cache=True, nogil=True, inline="always")
def _hysteresis(x, z, jac, v, A, hc, beta, gamma, discrete):  # pragma: no cover (compiled)
    """``phi(a) eta`` (discrete; ``eta`` continuous) into the last state's row of ``v`` and,
    with ``jac``, its state derivatives into ``A``; returns ``(d_v, d_a, drive, sign z)``
    for the parameters' sensitivities."""
    n, d = x.shape[0], z.shape[0]
    drive = 0.0
    for j in range(d):
        drive += z[j] * hc[j]
    zz = x[n - 1]
    sz, sv = np.sign(zz), np.sign(drive)
    a = beta * abs(drive) + gamma * drive * sz
    e = drive - a * zz
    phi, dphi = 1.0, 0.0
    if discrete:
        if abs(a) < 1e-4:
            phi, dphi = 1.0 - a / 2.0 + a * a / 6.0, -0.5 + a / 3.0 - a * a / 8.0
        else:
            em = np.exp(-min(a, 700.0))
            phi, dphi = -np.expm1(-a) / a, (em * (1.0 + a) - 1.0) / (a * a)
    v[n - 1] += phi * e
    d_a = dphi * e - phi * zz
    d_v = phi + d_a * (beta * sv + gamma * sz)
    if jac:
        for j in range(n):
            A[n - 1, j] += d_v * hc[j]
        A[n - 1, n - 1] += -phi * a
    return d_v, d_a, drive, sz


@nb.njit(cache=True, nogil=True, inline="always")
def _clip(x, S, lim, jac):  # pragma: no cover (compiled)
    """The clip: a state past its bound (or not finite) is held there, its sensitivity 0."""
    n, P = x.shape[0], S.shape[1]
    clipped = False
    for i in range(n):
        xi = x[i]
        if not np.isfinite(xi):
            x[i] = lim[i]
        elif abs(xi) > lim[i]:
            x[i] = lim[i] if xi > 0 else -lim[i]
        else:
            continue
        clipped = True
        if jac:
            for q in range(P):
                S[i, q] = 0.0
    if clipped and jac:
        for i in range(n):
            for q in range(P):
                if not np.isfinite(S[i, q]):
                    S[i, q] = 0.0


@nb.njit(cache=True, nogil=True, inline="always")
def _buffers(b, x0, S0, G, Ef, Eg, F, m, br):  # pragma: no cover (compiled)
    """Window ``b``'s start state and sensitivity (copies) and its work arrays: the bases'
    variables, powers, monomials and their Jacobians (state equation, then output), the
    update and its sensitivity, ``f_x`` and ``g_x``, the branches' ``h`` and ``h'``, and
    the map from ``z = [x, u]`` to the state."""
    n, p, P = x0.shape[1], G.shape[0], S0.shape[2]
    top_f = max(1, Ef.max()) if Ef.size else 1
    top_g = max(1, Eg.max()) if Eg.size else 1
    Lf, Lg, dg = F.shape[1], G.shape[1], Eg.shape[1]
    r = br[2].shape[0]
    smap = np.empty(n + m, dtype=np.int64)  # z = [x, u]: the state's entries, then inputs
    for j in range(n + m):
        smap[j] = j if j < n else -1
    return (x0[b].copy(), S0[b].copy(), np.empty(n + m), np.empty((n + m, top_f + 1)),
            np.empty(Lf), np.empty((Lf, n)),
            np.empty(dg), np.empty((dg, top_g + 1)), np.empty(Lg), np.empty((Lg, n)),
            np.empty(n), np.empty((n, P)), np.zeros((n, n)), np.zeros((p, n)), np.empty(r),
            np.empty(r), smap)  # fmt: skip


@nb.njit(cache=True, nogil=True, inline="always")
def _observe(b, k, x, u, S, X, y, dy, G, sg, rg, cg, Pf, feed_g, jac, first, param_jac,
             keep_states, zg, pwg, psi, dpsi, Ag):  # fmt: skip  # pragma: no cover (compiled)
    """Sample ``k`` of window ``b``: its state kept (``keep_states``), its output and, after
    the burn-in ``first``, the output's sensitivity (`_output`); returns its input."""
    uk = u[b, k]
    if keep_states:
        X[b, k] = x
    _output(x, uk, S, G, sg, rg, cg, Pf, feed_g, jac and k >= first, param_jac, zg, pwg, psi,
            dpsi, Ag, y[b, k], dy, b, k - first)  # fmt: skip
    return uk


@nb.njit(cache=True, nogil=True, inline="always")
def _output(x, uk, S, G, sg, rg, cg, Pf, feed_g, keep, param_jac, zg, pwg, psi, dpsi, Ag, yk,
            dy, b, k):  # fmt: skip  # pragma: no cover (compiled)
    """The output ``G psi(x, u)`` into ``yk`` and, with ``keep``, its sensitivity
    ``g_x S (+ g_theta)`` into ``dy[b, k]``."""
    n, m = x.shape[0], uk.shape[0]
    for j in range(n):
        zg[j] = x[j]
    if feed_g:
        for j in range(m):
            zg[n + j] = uk[j]
    _basis(zg, sg, pwg, psi, dpsi, n, keep)
    _map(G, psi, dpsi, keep, yk, Ag, sg)
    if keep:
        dyk = dy[b, k]
        _times(Ag, S, dyk)
        if param_jac:
            for kk in range(rg.shape[0]):
                dyk[rg[kk], Pf + kk] += psi[cg[kk]]


@nb.njit(cache=True, parallel=True)
def _run_discrete(x0, u, S0, F, G, Ef, Eg, rf, cf, rg, cg, feed_g, h, substeps, lim,
                  jac, param_jac, keep_states, first, y, dy, X, xf, br,
                  hy):  # fmt: skip  # pragma: no cover
    """`StateSpaceStructure`'s windows in discrete time: ``x[k+1] = F phi(x[k], u[k])``
    (with branches and a hysteresis state), the sensitivity carried alongside."""
    B, W, m = u.shape
    n, Pf = x0.shape[1], rf.shape[0]
    sf, sg = _support(Ef) + _columns(Ef, n), _support(Eg) + _columns(Eg, n)
    for b in nb.prange(B):
        x, S, zf, pwf, phi, dphi, zg, pwg, psi, dpsi, v, dv, A, Ag, hb, db, smap = _buffers(
            b, x0, S0, G, Ef, Eg, F, m, br
        )
        for k in range(W):
            uk = _observe(b, k, x, u, S, X, y, dy, G, sg, rg, cg, Pf, feed_g, jac, first,
                          param_jac, keep_states, zg, pwg, psi, dpsi, Ag)  # fmt: skip
            _rate(x, uk, S, F, sf, rf, cf, jac, param_jac, v, dv, zf, pwf, phi, dphi, br,
                  A, hb, db, smap, hy, True)  # fmt: skip
            x[:] = v
            if jac:  # the new sensitivity is dv's buffer: swapped, not copied
                S, dv = dv, S
            _clip(x, S, lim, jac)
        xf[b] = x


@nb.njit(cache=True, parallel=True)
def _run_continuous(x0, u, S0, F, G, Ef, Eg, rf, cf, rg, cg, feed_g, h, substeps, lim,
                    jac, param_jac, keep_states, first, y, dy, X, xf, br,
                    hy):  # fmt: skip  # pragma: no cover
    """`StateSpaceStructure`'s windows in continuous time: ``substeps`` RK4 steps of
    ``x' = F phi(x, u)`` a sample, the input held, the sensitivity through every stage."""
    B, W, m = u.shape
    n, P, Pf = x0.shape[1], S0.shape[2], rf.shape[0]
    sf, sg = _support(Ef) + _columns(Ef, n), _support(Eg) + _columns(Eg, n)
    for b in nb.prange(B):
        x, S, zf, pwf, phi, dphi, zg, pwg, psi, dpsi, v, dv, A, Ag, hb, db, smap = _buffers(
            b, x0, S0, G, Ef, Eg, F, m, br
        )
        xs, Ss = np.empty(n), np.empty((n, P))
        xacc, Sacc = np.empty(n), np.empty((n, P))
        for k in range(W):
            uk = _observe(b, k, x, u, S, X, y, dy, G, sg, rg, cg, Pf, feed_g, jac, first,
                          param_jac, keep_states, zg, pwg, psi, dpsi, Ag)  # fmt: skip
            for _ in range(substeps):
                for stage in range(4):
                    if stage == 0:
                        xs[:] = x
                        if jac:
                            Ss[:, :] = S
                    _rate(xs, uk, Ss, F, sf, rf, cf, jac, param_jac, v, dv, zf, pwf, phi,
                          dphi, br, A, hb, db, smap, hy, False)  # fmt: skip
                    wgt = 1.0 if stage in (0, 3) else 2.0
                    step = 0.5 * h if stage < 2 else h
                    if stage == 0:
                        xacc[:] = v
                        if jac:
                            Sacc[:, :] = dv
                    else:
                        for i in range(n):
                            xacc[i] += wgt * v[i]
                        if jac:
                            for i in range(n):
                                for q in range(P):
                                    Sacc[i, q] += wgt * dv[i, q]
                    if stage < 3:
                        for i in range(n):
                            xs[i] = x[i] + step * v[i]
                        if jac:
                            for i in range(n):
                                for q in range(P):
                                    Ss[i, q] = S[i, q] + step * dv[i, q]
                for i in range(n):
                    x[i] = x[i] + (h / 6.0) * xacc[i]
                if jac:
                    for i in range(n):
                        for q in range(P):
                            S[i, q] = S[i, q] + (h / 6.0) * Sacc[i, q]
            _clip(x, S, lim, jac)
        xf[b] = x


def _run(x0, u, S0, F, G, Ef, Eg, rf, cf, rg, cg, feed_g, continuous, h, substeps, *rest):
    """The state program: the discrete or the continuous kernel, each compiled on its first
    call only (a discrete-time user never waits for the RK4 kernel's compilation)."""
    run = _run_continuous if continuous else _run_discrete
    run(x0, u, S0, F, G, Ef, Eg, rf, cf, rg, cg, feed_g, h, substeps, *rest)


@nb.njit(cache=True, nogil=True, inline="always")
def _lagged_branches(z, smap, S, br, jac, param_jac, v, dv, vs):  # pragma: no cover (compiled)
    """The lagged kernel's branches: ``v += W tanh(V'z + b)`` and, with ``jac``, ``dv`` its
    sensitivity term by term (as `_BranchTerms._add_branches`; the state kernel gathers them
    in the step's Jacobian first, `_branches`): ``z_j`` is the window's entry ``smap[j]``, or
    an input where that is negative."""
    Wb, Vb, bb, oW, oV, ob, kb = br
    r, P, rows, nz = bb.shape[0], S.shape[1], v.shape[0], z.shape[0]
    for k in range(r):
        hk, dk = _activation(z, Vb, bb, kb, k)
        if jac:
            for q in range(P):
                acc = 0.0
                for j in range(nz):
                    i = smap[j]
                    if i >= 0:
                        acc += Vb[j, k] * S[i, q]
                vs[q] = acc
        for i in range(rows):
            v[i] += Wb[i, k] * hk
            if jac:
                c = Wb[i, k] * dk
                for q in range(P):
                    dv[i, q] += c * vs[q]
                if param_jac:
                    dv[i, oW + i * r + k] += hk
                    for j in range(nz):
                        dv[i, oV + j * r + k] += c * z[j]
                    dv[i, ob + k] += c


@nb.njit(cache=True, parallel=True)
def _run_lagged(x0, u, S0, Theta, E, rt, ct, zmap, ny, nu_lags, lim, jac, param_jac,
                keep_states, first, y, dy, X, xf, br):  # fmt: skip  # pragma: no cover
    """The lagged form's windows (`LaggedStructure.evaluate`, with `BranchedLaggedStructure`'s
    tanh branches): ``y[k] = Theta phi(z) + W tanh(V'z + b)`` over the regressors ``z``
    (``zmap[j]``: the window entry ``z_j`` is, or ``-1 - i`` for the input ``u_i[k]``), its
    sensitivity, the window's shift and the clip, term by term as the NumPy path."""
    B, W, m = u.shape
    n, p, P = x0.shape[1], Theta.shape[0], S0.shape[2]
    L, nz = Theta.shape[1], E.shape[1]
    top = max(1, E.max()) if E.size else 1
    sup = _support(E) + _columns(E, nz)
    for b in nb.prange(B):
        x = x0[b].copy()
        S = S0[b].copy()
        z, pw = np.empty(nz), np.empty((nz, top + 1))
        phi, dphi = np.empty(L), np.empty((L, nz))
        yk, dyk = np.empty(p), np.empty((p, P))
        xn, Sn = np.empty(n), np.empty((n, P))
        vs, A = np.empty(P), np.empty((p, nz))
        for k in range(W):
            uk = u[b, k]
            if keep_states:
                X[b, k] = x
            for j in range(nz):
                z[j] = x[zmap[j]] if zmap[j] >= 0 else uk[-1 - zmap[j]]
            _basis(z, sup, pw, phi, dphi, nz, jac)
            _map(Theta, phi, dphi, jac, yk, A, sup)
            if jac:  # term by term (see `_lagged_branches`): each regressor's row of S
                for i in range(p):
                    for q in range(P):
                        dyk[i, q] = 0.0
                    for j in range(nz):
                        if zmap[j] >= 0 and A[i, j] != 0.0:
                            for q in range(P):
                                dyk[i, q] += A[i, j] * S[zmap[j], q]
            if jac and param_jac:
                for kk in range(rt.shape[0]):
                    dyk[rt[kk], kk] += phi[ct[kk]]
            _lagged_branches(z, zmap, S, br, jac, param_jac, yk, dyk, vs)
            y[b, k] = yk
            if jac and k >= first:
                dy[b, k - first] = dyk
            # the window one sample on: y[k] first, the lags shifted, u[k] into the input lags
            for i in range(p):
                xn[i] = yk[i]
            for i in range(p, ny):
                xn[i] = x[i - p]
            if nu_lags:
                for i in range(m):
                    xn[ny + i] = uk[i]
                for i in range(ny + m, n):
                    xn[i] = x[i - m]
            if jac:
                for q in range(P):
                    for i in range(p):
                        Sn[i, q] = dyk[i, q]
                    for i in range(p, ny):
                        Sn[i, q] = S[i - p, q]
                    if nu_lags:
                        for i in range(m):
                            Sn[ny + i, q] = 0.0
                        for i in range(ny + m, n):
                            Sn[i, q] = S[i - m, q]
                S[:, :] = Sn
            x[:] = xn
            _clip(x, S, lim, jac)
        xf[b] = x


@nb.njit(cache=True, nogil=True)
def _lti(M, drive, X):  # pragma: no cover (compiled)
    """``X[k+1] = M X[k] + drive[k]`` in place, for matrix-valued states ``X`` (K, n, q)."""
    K, n, q = X.shape
    for k in range(K - 1):
        for i in range(n):
            for j in range(q):
                acc = drive[k, i, j]
                for c in range(n):
                    acc += M[i, c] * X[k, c, j]
                X[k + 1, i, j] = acc


#: `taylorid.dynamics._loop.loop_steps` compiled: the hysteresis start's loop.
_loop = nb.njit(cache=True, nogil=True)(loop_steps)


def build() -> Any:
    """The compiled window kernels, state form and lagged form (compiled on their first
    call, then cached on disk)."""
    return _run, _run_lagged


def build_lti() -> Any:
    """The compiled linear recursion and hysteresis loop."""
    return _lti, _loop
