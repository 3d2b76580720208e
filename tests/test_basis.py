import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import taylorid.utils._memory as memory_mod
from taylorid import MonomialLibrary, Term, n_features
from taylorid.exceptions import DataError


def brute_force_count(p, degrees):
    total = 0
    for k in degrees:
        seen = set()
        for combo in itertools.product(range(p), repeat=k):
            seen.add(tuple(sorted(combo)))
        total += len(seen)
    return total


@settings(max_examples=60, deadline=None)
@given(
    p=st.integers(min_value=1, max_value=7),
    degrees=st.sets(st.integers(min_value=0, max_value=5), min_size=1, max_size=4),
)
def test_count_matches_brute_force_enumeration(p, degrees):
    degrees = sorted(degrees)
    expected = brute_force_count(p, degrees)
    assert n_features(p, degrees) == expected
    lib = MonomialLibrary(degrees).fit(np.zeros((1, p)))
    assert lib.n_output_features_ == expected
    assert lib.powers_.shape == (expected, p)
    # every row is a distinct exponent vector of one of the requested degrees
    assert len({tuple(r) for r in lib.powers_}) == expected
    assert set(lib.powers_.sum(axis=1)) <= set(degrees)


def test_paper_counts():
    assert n_features(6, (1, 3)) == 62  # the paper's L for 5 states + 1 input
    assert n_features(6, (0, 1, 2, 3)) == 84
    assert n_features(6, (1, 2, 3), include_bias=True) == 84
    assert n_features(6, (3,)) == math.comb(8, 3) == 56


def test_feature_order_is_the_papers():
    p = 4
    lib = MonomialLibrary(degrees=(1, 3)).fit(np.zeros((1, p)))
    expected = [(i,) for i in range(p)] + list(itertools.combinations_with_replacement(range(p), 3))
    for row, combo in zip(lib.powers_, expected, strict=True):
        want = np.zeros(p, dtype=int)
        for i in combo:
            want[i] += 1
        assert row.tolist() == want.tolist()
    names = lib.get_feature_names(["x1", "x2", "x3", "x4"])
    assert names[:7] == ["x1", "x2", "x3", "x4", "x1^3", "x1^2 x2", "x1^2 x3"]
    assert names[-1] == "x4^3"
    assert "x1 x2 x3" in names


def test_degree_blocks_follow_the_given_order():
    lib = MonomialLibrary(degrees=(3, 1)).fit(np.zeros((1, 2)))
    assert lib.get_feature_names(["a", "b"]) == ["a^3", "a^2 b", "a b^2", "b^3", "a", "b"]


@pytest.mark.parametrize("degrees", [(1, 3), (0, 1, 2, 3), (2, 4), (5,), 3])
def test_transform_equals_products_of_powers(rng, degrees):
    z = rng.standard_normal((20_000, 5))  # crosses the internal row chunk
    lib = MonomialLibrary(degrees=degrees).fit(z)
    got = lib.transform(z)
    want = np.prod(z[:, None, :] ** lib.powers_[None, :, :], axis=2)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)
    assert got.dtype == np.float64 and got.flags.c_contiguous


def test_extra_terms_are_appended_and_named(rng):
    z = rng.standard_normal((50, 2))
    lib = MonomialLibrary(
        degrees=(1,),
        extra_terms=[Term("sign", 1), Term("tanh", 1, 0.01), ("x1 sq", lambda zz: zz[:, 0] ** 2)],
    ).fit(z)
    theta = lib.transform(z)
    assert lib.get_feature_names(["x1", "x2"]) == ["x1", "x2", "sign(x2)", "tanh(x2/0.01)", "x1 sq"]
    np.testing.assert_allclose(theta[:, 2], np.sign(z[:, 1]))
    np.testing.assert_allclose(theta[:, 3], np.tanh(z[:, 1] / 0.01))
    np.testing.assert_allclose(theta[:, 4], z[:, 0] ** 2)
    assert lib.terms_[0] == Term("sign", 1) and lib.terms_[2] is None


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"degrees": ()}, "at least one degree"),
        ({"degrees": (1, -1)}, "non-negative"),
        ({"degrees": (1, 1)}, "must not repeat"),
        ({"degrees": "ab"}, "integers"),
        ({"extra_terms": [42]}, r"extra_terms\[0\]"),
        ({"extra_terms": [Term("sign", 5)]}, "variable index 5"),
    ],
)
def test_bad_parameters_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MonomialLibrary(**kwargs).fit(np.zeros((1, 2)))


def test_term_validation():
    with pytest.raises(ValueError, match="Unknown term kind 'cube'"):
        Term("cube", 0)
    with pytest.raises(ValueError, match="scale must be positive"):
        Term("tanh", 0, 0.0)
    assert Term.from_dict(Term("tanh", 2, 0.5).to_dict()) == Term("tanh", 2, 0.5)


def test_refuses_a_basis_that_does_not_fit_in_memory(monkeypatch):
    monkeypatch.setattr(memory_mod, "available_memory", lambda: 1_000_000)
    lib = MonomialLibrary((1, 3)).fit(np.zeros((1, 6)))
    z = np.zeros((10_000, 6))
    with pytest.raises(MemoryError, match=r"10000 x 62 x 8 bytes = 0\.00 GB.*chunk_size"):
        lib.transform(z)
    out = np.empty((10_000, 62))  # a caller-provided buffer is used as is
    assert lib.transform(z, out=out) is out


def test_wrong_number_of_variables():
    lib = MonomialLibrary().fit(np.zeros((1, 3)))
    with pytest.raises(DataError, match="Expected 3 variables in z, got 2"):
        lib.transform(np.zeros((4, 2)))


def test_jacobian_matches_finite_differences(rng):
    z = rng.standard_normal((5, 3))
    lib = MonomialLibrary((1, 2, 3)).fit(z)
    jac = lib.jacobian(z)
    h = 1e-6
    for j in range(3):
        dz = np.zeros(3)
        dz[j] = h
        fd = (lib.transform(z + dz) - lib.transform(z - dz)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, j], fd, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize(
    ("degrees", "bias", "p"),
    [((1, 3), False, 6), ((1, 2, 3), True, 4), ((2,), False, 3), ((0, 1, 4), False, 2)],
)
def test_the_compiled_basis_kernel_gives_the_numpy_paths_numbers_exactly(degrees, bias, p):
    """Both compute each monomial as the same parent times the same variable, so the two
    paths agree bit for bit; row counts around the kernel's block and its threshold, a
    strided z and an extra term after the monomials included."""
    pytest.importorskip("numba")
    from taylorid.basis._kernel import BLOCK_ROWS
    from taylorid.utils._kernel_choice import use_kernel

    rng = np.random.default_rng(3)
    lib = MonomialLibrary(degrees, include_bias=bias, extra_terms=[Term("tanh", 0, 0.5)]).build(p)
    for n in (5, 255, 256, BLOCK_ROWS * 7 + 3, 5000):
        z = rng.uniform(-2, 2, (n, 2 * p))[:, ::2]  # not contiguous
        with use_kernel("numpy"):
            ref = lib.transform(z)
        with use_kernel("numba"):
            got = lib.transform(z)
        assert np.array_equal(got, ref), (degrees, n)
