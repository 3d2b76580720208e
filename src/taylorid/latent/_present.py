"""What a fitted `TaylorIOModel` says of itself: its parameters with standard errors,
a summary like MATLAB's ``present``, and its report.

The standard errors come from ``diagnostics_["uncertainty"]``, which the fit computes
from the Gauss-Newton matrix at its optimum (`parameter_uncertainty`) and the model
file keeps.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..dynamics._equations import scaling_lines
from ..dynamics._parameters import parameter_names
from ..exceptions import DataError
from ..utils._validation import check_is_fitted

__all__ = ["IOPresentMixin"]


class IOPresentMixin:
    """``equations``, ``parameter_table``, ``summary``, ``to_c`` and ``report`` of a fitted
    input-output model."""

    def equations(self, precision: int = 4, tol: float = 0.0) -> str:
        """The identified equations in scaled variables, then the scaling."""
        check_is_fitted(self, "theta_")
        return self.system_.equations("text", precision, tol=tol)

    def parameter_table(self) -> list[dict[str, Any]]:
        """Each parameter: ``equation``, ``term``, ``value`` and ``stderr`` (scaled coordinates).

        Raises `DataError` where the fit computed no standard errors (a model built
        with `from_system`, or a free run that diverged), with the reason.

        Examples
        --------
        >>> import taylorid as ti
        >>> rng = np.random.default_rng(0)
        >>> u = rng.standard_normal(500)
        >>> y = np.convolve(u, [0.0, 0.5, 0.25])[:500] + 0.01 * rng.standard_normal(500)
        >>> m = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=5).fit(u, y)
        >>> rows = m.parameter_table()
        >>> sorted(rows[0])
        ['equation', 'stderr', 'term', 'value']
        """
        check_is_fitted(self, "theta_")
        info = self.diagnostics_.get("uncertainty") or {}
        se = info.get("stderr")
        if se is None:
            why = info.get("reason", "the fit computed none (a model built from a system)")
            raise DataError(f"No standard errors: {why}.")
        theta = self.system_.theta
        if len(se) != len(theta):
            raise DataError(f"No standard errors: {len(se)} for {len(theta)} parameters.")
        return [
            {
                "equation": eq,
                "term": term,
                "value": float(v),
                "stderr": float("inf") if s is None else float(s),
            }
            for (eq, term), v, s in zip(parameter_names(self.system_), theta, se, strict=True)
        ]

    def summary(self, precision: int = 4) -> str:
        """The model in one text, as MATLAB's ``present``: form, equations with standard
        errors, parameters, and how it was estimated and how well.

        Examples
        --------
        >>> import taylorid as ti
        >>> rng = np.random.default_rng(0)
        >>> u = rng.standard_normal(500)
        >>> y = np.convolve(u, [0.0, 0.5, 0.25])[:500]
        >>> m = ti.TaylorIOModel(n_states=2, degrees=(1,), max_iter=5).fit(u, y)
        >>> m.summary().splitlines()[0].startswith("TaylorIOModel: discrete time,")
        True
        """
        check_is_fitted(self, "theta_")
        s, d = self.system_, self.diagnostics_
        dt = "1 (none was given)" if s.time == "discrete" and s.dt == 1.0 else f"{s.dt:g}"
        lines = [
            f"TaylorIOModel: {s.time} time, {s.n_states} state{'' if s.n_states == 1 else 's'}, "
            f"input {', '.join(s.input_names)}, output {', '.join(s.output_names)}",
            f"sample time: {dt}",
        ]
        sel = d.get("selection")
        if isinstance(sel, dict) and "chosen" in sel:
            lines.append(f"form: {sel['chosen']} ({sel.get('reason', '')})")
        lines.append("")
        lines += self._equations_with_errors(precision)
        info = d.get("uncertainty") or {}
        lines.append("")
        eff = d.get("effective_parameters")
        lines.append(
            f"parameters: {s.n_params}"
            + ("" if eff is None else f" (effective {float(eff):.1f})")
            + (
                f"; the data determine {info['rank']} directions, condition {info['condition']:.3g}"
                if info.get("stderr") is not None
                else ""
            )
        )
        if "fit_seconds" in d:
            lines.append(
                f"status: estimated by simulation error in {d['fit_seconds']:.3g} s; "
                f"held-out MSE {d.get('held_out_mse', np.nan):.4g} (scaled)"
                + (
                    f", residual variance {info['sigma2']:.4g}"
                    if info.get("sigma2") is not None
                    else ""
                )
            )
        floor = d.get("floor")
        if isinstance(floor, dict) and "beaten" in floor:
            verdict = "beats" if floor["beaten"] else "does NOT beat"
            lines.append(
                f"floor: {verdict} the mean ({floor.get('mean', np.nan):.4g}) and a "
                f"least-squares ARX ({floor.get('arx', {}).get('held_out_mse', np.nan):.4g}) "
                "on held-out data"
            )
        return "\n".join(lines)

    def _equations_with_errors(self, precision: int) -> list[str]:
        """Each equation's terms as ``value (± stderr) term``; without errors, the equations."""
        try:
            rows = self.parameter_table()
        except DataError:
            return self.equations(precision).splitlines()
        by_eq: dict[str, list[str]] = {}
        for r in rows:
            if not f"{abs(r['value']):.{precision}f}".strip("0."):
                continue  # rounds to zero in scaled coordinates, as the equations drop it
            term = "" if r["term"] == "1" else f" {r['term']}"
            by_eq.setdefault(r["equation"], []).append(
                f"{r['value']:+.{precision}f} (±{r['stderr']:.2g}){term}"
            )
        out = ["equations, scaled coordinates (± one standard error):"]
        out += [f"  {eq}: {' '.join(terms)}" for eq, terms in by_eq.items()]
        out += [f"  {line}" for line in scaling_lines(self.system_)]
        return out

    def to_c(self) -> str:
        """A C99 header: ``f``, ``g``, the rest state and the model's own extended Kalman
        filter (`taylorid.dynamics._c_observer`), so that a target starts the model from
        measured samples; its one-step predictions are `predict`'s (``horizon=1``).

        The rest state is the one at the estimation data's mean input; where the model
        has none (Newton does not converge) the observer starts at the origin.
        """
        from ..dynamics._c_observer import c_with_observer
        from ._predict import noise_covariances

        check_is_fitted(self, "theta_")
        s = self.system_
        try:
            x_rest = s.rest_state(s.u_offset)
        except DataError:
            x_rest = np.zeros(s.n_states)
        Q, R = noise_covariances(self)
        return c_with_observer(s, Q, R, x_rest)

    def report(self, data: Any, path: Any, **options: Any) -> Any:
        """Write the HTML report of this model on ``data`` (`taylorid.report`)."""
        from ..reporting._report import report

        return report(self, data, path, **options)
