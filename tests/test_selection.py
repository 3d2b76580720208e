"""Model selection by cross-validation and information criteria."""

import numpy as np

from taylorid import (
    STLSQ,
    TaylorModel,
)
from taylorid.state import information_criterion, select_model


def test_select_model_by_cv_and_bic(duffing):
    _, d = duffing
    cands = [{"degrees": (1,)}, {"degrees": (1, 3)}, {"degrees": (1, 2, 3, 4, 5)}]
    cv = select_model(TaylorModel(), cands, d.x, d.u, d.t)
    assert cv.best_params == {"degrees": (1, 3)} or cv.best_params == {"degrees": (1, 2, 3, 4, 5)}
    assert cv.table[0]["score"] > 10 * cv.table[1]["score"]  # linear is clearly worse
    rng = np.random.default_rng(1)
    xd = d.x_dot + 0.05 * rng.standard_normal(d.x.shape)
    bic = select_model(TaylorModel(), cands, d.x, d.u, x_dot=xd, criterion="bic")
    assert bic.best_params == {"degrees": (1, 3)}  # BIC penalises the 56-term quintic
    sparse = select_model(
        TaylorModel(degrees=(1, 2, 3)),
        [{"solver": STLSQ(t)} for t in (0.0, 0.01)],
        d.x,
        d.u,
        x_dot=xd,
        criterion="bic",
    )
    assert sparse.best_params["solver"].threshold == 0.01
    assert information_criterion(sparse.best_model, "aic") < information_criterion(
        TaylorModel(degrees=(1, 2, 3)).fit(d.x, d.u, x_dot=xd), "aic"
    )


# ---------------------------------------------------------------- simulation
