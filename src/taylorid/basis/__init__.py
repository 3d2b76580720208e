"""The multivariable Taylor basis and the named extra terms beside it.

`MonomialLibrary` (every monomial of the chosen degrees over ``z = [x, u]``,
plus extra terms), `ActiveBasis` (the columns a model keeps), and the term-kind
registry (`register_term_kind`): a new kind of named term is one function there,
and the basis, both estimators and the model files take it.
"""

from ._library import ActiveBasis, MonomialLibrary, n_features, term_support
from ._terms import (
    Term,
    get_term_kind,
    list_term_kinds,
    register_term_kind,
    unregister_term_kind,
)

__all__ = [
    "ActiveBasis",
    "MonomialLibrary",
    "Term",
    "get_term_kind",
    "list_term_kinds",
    "n_features",
    "register_term_kind",
    "term_support",
    "unregister_term_kind",
]
