"""A C99 model that starts itself from measurements: the model's own extended Kalman filter.

`c_with_observer` extends the C export of a state-space `TaylorSystem` (``f`` and ``g``,
`render_equations`) with what a target needs to run it on measured samples:

- the rest state it can start from, and the filter's covariances ``Q``, ``R`` and
  start ``P0`` (the ones `TaylorIOModel.predict` uses);
- ``taylorid_observer_start``, ``_output`` (the one-step prediction), ``_update``
  (the measurement update, Joseph's form) and ``_predict`` (the time update), the
  same filter as `taylorid.dynamics._observer.extended_kalman`, sample for sample.

The Jacobians are exact: ``f`` and ``g`` are compiled a second time over
``double complex`` and differentiated by the complex step, ``df/dx_j =
Im f(x + i h e_j) / h`` with ``h = 1e-20``, which has no subtraction and so no
cancellation: the derivative to rounding, as the Python filter's analytic
Jacobians. Functions without a complex continuation get one that agrees on the
real line: ``|a|`` is ``a sign(Re a)``, ``sign(a)`` is ``sign(Re a)``.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from ..exceptions import DataError

__all__ = ["COMPLEX_STEP", "c_with_observer"]

#: The complex step: far below any coefficient's rounding, far above the underflow.
COMPLEX_STEP = 1e-20

_SIGN = re.compile(r"\(double\)\(\((.+?) > 0\) - \(\1 < 0\)\)")


def _function(text: str, name: str) -> str:
    """The whole definition of ``static inline void name(...)`` in the C text."""
    start = text.index(f"static inline void {name}(")
    end = text.index("\n}\n", start) + 3
    return text[start:end]


def _complex(code: str, name: str) -> str:
    """A C function of ``taylorid_f`` / ``_g`` / ``_z`` over ``double complex`` states."""
    code = _SIGN.sub(r"taylorid_csign(\1)", code)
    code = code.replace("fabs(a) > 1e-12", "@REAL_ABS_A@ > 1e-12")  # a test, kept real
    code = re.sub(r"\bfabs\(", "taylorid_cabs(", code)
    code = code.replace("@REAL_ABS_A@", "fabs(creal(a))")
    code = re.sub(r"\bexpm1\(", "taylorid_cexpm1(", code)
    for fn in ("tanh", "sin", "cos", "exp", "log"):
        code = re.sub(rf"\b{fn}\(", f"c{fn}(", code)
    head, body = code.split("{", 1)
    head = head.replace(f"void {name}(", f"void {name}c(")
    head = head.replace("const double *x", "const double complex *x")
    head = head.replace("double *out", "double complex *out").replace(
        "double *y", "double complex *y"
    )
    head = head.replace("double *z", "double complex *z")
    body = re.sub(r"(?m)^(\s+)double ", r"\1double complex ", body)
    body = body.replace("taylorid_z(x, u, z)", "taylorid_zc(x, u, z)")
    return head + "{" + body


def _array(name: str, values: np.ndarray) -> str:
    vals = ", ".join(repr(float(v)) for v in np.ravel(values)) or "0.0"
    return f"static const double {name}[{max(np.size(values), 1)}] = {{{vals}}};"


_HELPERS = r"""
/* ---- the observer: the model's extended Kalman filter, exact Jacobians ---------------
 * x is the model's scaled latent state; u and y are in the user's units (the names and
 * scalings above). One sample: y_hat = output(u[k]); update(u[k], y[k]); predict(u[k]).
 * Start from a state estimate, or from taylorid_x_rest with P0: the filter converges. */
#include <complex.h>

#define TAYLORID_COMPLEX_STEP 1e-20

static inline double complex taylorid_cabs(double complex a)
{
    return creal(a) < 0 ? -a : a;
}

static inline double complex taylorid_csign(double complex a)
{
    return (double)((creal(a) > 0) - (creal(a) < 0));
}

static inline double complex taylorid_cexpm1(double complex a)
{
    double re = creal(a), im = cimag(a);
    return (expm1(re) * cos(im) + (cos(im) - 1.0)) + I * (exp(re) * sin(im));
}
"""

_FILTER = r"""
static inline void taylorid_stepc(const double complex *x, const double *u, double complex *xn)
{
#if TAYLORID_DISCRETE
    taylorid_fc(x, u, xn);
#else
    double complex a[TAYLORID_N_STATES], k1[TAYLORID_N_STATES], k2[TAYLORID_N_STATES];
    double complex k3[TAYLORID_N_STATES], k4[TAYLORID_N_STATES];
    const double h = TAYLORID_DT / TAYLORID_SUBSTEPS;
    int i, s;
    for (i = 0; i < TAYLORID_N_STATES; ++i) xn[i] = x[i];
    for (s = 0; s < TAYLORID_SUBSTEPS; ++s) { /* RK4, the input held over the sample */
        taylorid_fc(xn, u, k1);
        for (i = 0; i < TAYLORID_N_STATES; ++i) a[i] = xn[i] + 0.5 * h * k1[i];
        taylorid_fc(a, u, k2);
        for (i = 0; i < TAYLORID_N_STATES; ++i) a[i] = xn[i] + 0.5 * h * k2[i];
        taylorid_fc(a, u, k3);
        for (i = 0; i < TAYLORID_N_STATES; ++i) a[i] = xn[i] + h * k3[i];
        taylorid_fc(a, u, k4);
        for (i = 0; i < TAYLORID_N_STATES; ++i)
            xn[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
#endif
}

/* The state one sample later and A = its Jacobian in x (row-major, n x n). */
static inline void taylorid_step_jacobian(const double *x, const double *u, double *xn, double *A)
{
    double complex xc[TAYLORID_N_STATES], out[TAYLORID_N_STATES];
    int i, j;
    for (j = 0; j < TAYLORID_N_STATES; ++j) {
        for (i = 0; i < TAYLORID_N_STATES; ++i) xc[i] = x[i];
        xc[j] += I * TAYLORID_COMPLEX_STEP;
        taylorid_stepc(xc, u, out);
        for (i = 0; i < TAYLORID_N_STATES; ++i) {
            A[i * TAYLORID_N_STATES + j] = cimag(out[i]) / TAYLORID_COMPLEX_STEP;
            xn[i] = creal(out[i]); /* the same for every j: h^2 is far below rounding */
        }
    }
}

/* The scaled outputs (y - offset) / scale and C = their Jacobian in x (p x n). */
static inline void taylorid_output_jacobian(const double *x, const double *u, double *ys, double *C)
{
    double complex xc[TAYLORID_N_STATES], out[TAYLORID_N_OUTPUTS];
    int i, j;
    for (j = 0; j < TAYLORID_N_STATES; ++j) {
        for (i = 0; i < TAYLORID_N_STATES; ++i) xc[i] = x[i];
        xc[j] += I * TAYLORID_COMPLEX_STEP;
        taylorid_gc(xc, u, out);
        for (i = 0; i < TAYLORID_N_OUTPUTS; ++i) {
            C[i * TAYLORID_N_STATES + j] =
                cimag(out[i]) / TAYLORID_COMPLEX_STEP / taylorid_y_scale[i];
            ys[i] = (creal(out[i]) - taylorid_y_offset[i]) / taylorid_y_scale[i];
        }
    }
}

typedef struct {
    double x[TAYLORID_N_STATES];                     /* the state estimate */
    double P[TAYLORID_N_STATES * TAYLORID_N_STATES]; /* its covariance, row-major */
} taylorid_observer;

/* Start at x0 (NULL: the rest state) with the covariance P0. */
static inline void taylorid_observer_start(taylorid_observer *o, const double *x0)
{
    int i;
    for (i = 0; i < TAYLORID_N_STATES; ++i) o->x[i] = x0 ? x0[i] : taylorid_x_rest[i];
    for (i = 0; i < TAYLORID_N_STATES * TAYLORID_N_STATES; ++i) o->P[i] = taylorid_P0[i];
}

/* The output predicted for this sample from the past ones (user units). */
static inline void taylorid_observer_output(const taylorid_observer *o, const double *u, double *y)
{
    taylorid_g(o->x, u, y);
}

/* The measurement update with the measured outputs y (user units); 1 if S was singular
 * (the estimate is then kept), else 0. */
static inline int taylorid_observer_update(taylorid_observer *o, const double *u, const double *y)
{
    enum { N = TAYLORID_N_STATES, Pn = TAYLORID_N_OUTPUTS };
    double ys[Pn], C[Pn * N], S[Pn * Pn], KT[Pn * N], M[N * N], T[N * N];
    int i, j, k, r, piv;
    taylorid_output_jacobian(o->x, u, ys, C);
    for (i = 0; i < Pn; ++i) /* S = C P C' + R */
        for (j = 0; j < Pn; ++j) {
            double s = taylorid_R[i * Pn + j];
            for (k = 0; k < N; ++k)
                for (r = 0; r < N; ++r) s += C[i * N + k] * o->P[k * N + r] * C[j * N + r];
            S[i * Pn + j] = s;
        }
    for (i = 0; i < Pn; ++i) /* the right-hand side C P of S K' = C P */
        for (j = 0; j < N; ++j) {
            double s = 0.0;
            for (k = 0; k < N; ++k) s += C[i * N + k] * o->P[k * N + j];
            KT[i * N + j] = s;
        }
    for (k = 0; k < Pn; ++k) { /* Gaussian elimination with partial pivoting */
        double big = fabs(S[k * Pn + k]);
        piv = k;
        for (i = k + 1; i < Pn; ++i)
            if (fabs(S[i * Pn + k]) > big) { big = fabs(S[i * Pn + k]); piv = i; }
        if (!(big > 0.0)) return 1;
        if (piv != k) {
            for (j = 0; j < Pn; ++j) {
                double t = S[k * Pn + j];
                S[k * Pn + j] = S[piv * Pn + j];
                S[piv * Pn + j] = t;
            }
            for (j = 0; j < N; ++j) {
                double t = KT[k * N + j];
                KT[k * N + j] = KT[piv * N + j];
                KT[piv * N + j] = t;
            }
        }
        for (i = k + 1; i < Pn; ++i) {
            double f = S[i * Pn + k] / S[k * Pn + k];
            for (j = k; j < Pn; ++j) S[i * Pn + j] -= f * S[k * Pn + j];
            for (j = 0; j < N; ++j) KT[i * N + j] -= f * KT[k * N + j];
        }
    }
    for (k = Pn - 1; k >= 0; --k)
        for (j = 0; j < N; ++j) {
            double s = KT[k * N + j];
            for (i = k + 1; i < Pn; ++i) s -= S[k * Pn + i] * KT[i * N + j];
            KT[k * N + j] = s / S[k * Pn + k];
        }
    for (i = 0; i < N; ++i) { /* x += K (y_scaled - ys) */
        double s = 0.0;
        for (k = 0; k < Pn; ++k)
            s += KT[k * N + i] * ((y[k] - taylorid_y_offset[k]) / taylorid_y_scale[k] - ys[k]);
        o->x[i] += s;
    }
    for (i = 0; i < N; ++i) /* M = I - K C */
        for (j = 0; j < N; ++j) {
            double s = (i == j) ? 1.0 : 0.0;
            for (k = 0; k < Pn; ++k) s -= KT[k * N + i] * C[k * N + j];
            M[i * N + j] = s;
        }
    for (i = 0; i < N; ++i) /* T = M P */
        for (j = 0; j < N; ++j) {
            double s = 0.0;
            for (k = 0; k < N; ++k) s += M[i * N + k] * o->P[k * N + j];
            T[i * N + j] = s;
        }
    for (i = 0; i < N; ++i) /* P = T M' + K R K' (Joseph's form) */
        for (j = 0; j < N; ++j) {
            double s = 0.0;
            for (k = 0; k < N; ++k) s += T[i * N + k] * M[j * N + k];
            for (k = 0; k < Pn; ++k)
                for (r = 0; r < Pn; ++r)
                    s += KT[k * N + i] * taylorid_R[k * Pn + r] * KT[r * N + j];
            o->P[i * N + j] = s;
        }
    return 0;
}

/* The time update over one sample with the input u (user units). */
static inline void taylorid_observer_predict(taylorid_observer *o, const double *u)
{
    enum { N = TAYLORID_N_STATES };
    double xn[N], A[N * N], T[N * N];
    int i, j, k;
    taylorid_step_jacobian(o->x, u, xn, A);
    for (i = 0; i < N; ++i)
        for (j = 0; j < N; ++j) {
            double s = 0.0;
            for (k = 0; k < N; ++k) s += A[i * N + k] * o->P[k * N + j];
            T[i * N + j] = s;
        }
    for (i = 0; i < N; ++i)
        for (j = 0; j < N; ++j) {
            double s = taylorid_Q[i * N + j];
            for (k = 0; k < N; ++k) s += T[i * N + k] * A[j * N + k];
            o->P[i * N + j] = s;
        }
    for (i = 0; i < N; ++i) o->x[i] = xn[i];
}
"""


def c_with_observer(system: Any, Q: np.ndarray, R: np.ndarray, x_rest: np.ndarray) -> str:
    """The C99 header of ``system`` (`render_equations`) with its observer (see the module).

    ``Q``, ``R`` are the filter's covariances in scaled coordinates; ``x_rest`` is the
    state it starts from without an estimate.
    """
    if system.kind != "latent" or system.is_lagged:
        raise DataError(
            "the observer is for state-space input-output models: a lagged form's state is "
            "the window of measured samples, which its C export already takes."
        )
    text = system.equations("c")
    n, p = system.n_states, system.n_outputs
    consts = [
        f"#define TAYLORID_SUBSTEPS {int(system.substeps)}",
        "/* the rest state (scaled latent state) and the filter's covariances (scaled) */",
        _array("taylorid_x_rest", x_rest),
        _array("taylorid_Q", np.asarray(Q).reshape(n, n)),
        _array("taylorid_R", np.asarray(R).reshape(p, p)),
        _array("taylorid_P0", np.eye(n)),
    ]
    parts = [_complex(_function(text, nm), nm) for nm in ("taylorid_z", "taylorid_f", "taylorid_g")]
    block = "\n".join([_HELPERS, *consts, "", *parts, _FILTER])
    cut = text.rindex("#endif")
    return text[:cut] + block + "\n" + text[cut:]
