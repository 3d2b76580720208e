"""Validation of a fitted model on one or several experiments."""

from taylorid import (
    TaylorModel,
)


def test_validate_several_experiments(duffing):
    _, d = duffing
    m = TaylorModel(degrees=(1, 3)).fit(d.x, d.u, x_dot=d.x_dot)
    rep = m.validate(
        [d.x[:2000], d.x[4000:6000]], [d.u[:2000], d.u[4000:6000]], [d.t[:2000], d.t[4000:6000]]
    )
    assert len(rep.rows) == 4 and {r["experiment"] for r in rep.rows} == {0, 1}
    assert all(r["free_run_nrmse"] < 1e-3 for r in rep.rows)
    assert "experiment" in str(rep)
