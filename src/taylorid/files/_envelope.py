"""The parts of a model file around its model: ``diagnostics``, ``provenance`` and the
record of replaced registry entries, each checked when a file is read.

Commands read some of these fields (the k-step predictor reads
``diagnostics.held_out_mse``; ``simulate`` and ``validate`` read
``provenance.columns``), so every field a command reads has a type checked here, and
a file whose field is of the wrong type is refused with the field's name, as the
model section's fields are. Fields the tool does not know are kept (a newer version's)
but no command reads them. ``replaced`` records the built-in term kinds and structure
kinds that were replaced (`taylorid.utils._registry`) when the model was saved; a file
is refused where the kinds it uses compute something else here than where it was saved.
"""

from __future__ import annotations

import math
from typing import Any

from ..exceptions import ModelFileError
from ..utils._registry import replacements
from ..utils._validation import name_problem

__all__ = ["check_envelope", "replaced_in"]

#: Deepest nesting of objects and lists a ``diagnostics`` or ``provenance`` section may have.
MAX_DEPTH = 16

_NUMBERS = (
    "held_out_mse",
    "fit_seconds",
    "seconds",
    "initialisation_seconds",
    "cond",
    "effective_parameters",
)
_COUNTS = (
    "n_samples",
    "n_features",
    "rank",
    "n_parameters",
    "start_samples",
    "horizon",
    "block_rows",
    "n_states",
    "n_inputs",
    "n_outputs",
    "n_trajectories",
    "n_samples_trimmed",
)
_TEXTS = ("window_sums", "path", "method", "formulation", "refined")
_OBJECTS = (
    "selection",
    "candidates",
    "pruning",
    "stress_test",
    "initialisation",
    "horizon_selection",
    "block_rows_selection",
    "time_budget",
)
_LISTS = ("singular_values", "residual_norm", "column_scale", "n4sid_singular_values", "stages")


def _fail(name: str, field: str, why: str) -> ModelFileError:
    return ModelFileError(f"{name} is not a usable taylorid model file: {field} {why}")


def _depth(v: Any, limit: int) -> int:
    """Nesting depth of ``v``, counted up to ``limit + 1`` (no recursion)."""
    level, deepest = [(v, 0)], 0
    while level:
        node, d = level.pop()
        deepest = max(deepest, d)
        if deepest > limit:
            return deepest
        if isinstance(node, dict):
            level.extend((c, d + 1) for c in node.values())
        elif isinstance(node, list):
            level.extend((c, d + 1) for c in node)
    return deepest


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def check_diagnostics(diag: Any, name: str) -> dict[str, Any]:
    """``diagnostics`` as read: an object whose known fields have their types."""
    if not isinstance(diag, dict):
        raise _fail(name, "'diagnostics'", f"must be an object, got {type(diag).__name__}.")
    if _depth(diag, MAX_DEPTH) > MAX_DEPTH:
        raise _fail(name, "'diagnostics'", f"is nested deeper than {MAX_DEPTH} levels.")
    for key in _NUMBERS:
        v = diag.get(key)
        if v is not None and not (_is_number(v) and v >= 0):
            raise _fail(
                name, f"diagnostics.{key}", f"must be a number of 0 or more, got {v!r:.40}."
            )
    for key in _COUNTS:
        v = diag.get(key)
        if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
            raise _fail(name, f"diagnostics.{key}", f"must be a whole number, got {v!r:.40}.")
    for key, kind, word in (
        *((k, str, "text") for k in _TEXTS),
        *((k, dict, "an object") for k in _OBJECTS),
        *((k, list, "a list") for k in _LISTS),
    ):
        v = diag.get(key)
        if v is not None and not isinstance(v, kind):
            raise _fail(name, f"diagnostics.{key}", f"must be {word}, got {type(v).__name__}.")
    chosen = diag.get("selection", {}).get("chosen")
    if chosen is not None and not isinstance(chosen, str):
        raise _fail(name, "diagnostics.selection.chosen", "must be a candidate's name.")
    return diag


def check_provenance(prov: Any, name: str) -> dict[str, Any]:
    """``provenance`` as read: an object; its ``columns`` name columns by the name rule."""
    if not isinstance(prov, dict):
        raise _fail(name, "'provenance'", f"must be an object, got {type(prov).__name__}.")
    if _depth(prov, MAX_DEPTH) > MAX_DEPTH:
        raise _fail(name, "'provenance'", f"is nested deeper than {MAX_DEPTH} levels.")
    cols = prov.get("columns")
    if cols is None:
        return prov
    if not isinstance(cols, dict):
        raise _fail(name, "provenance.columns", "must be an object.")
    for key, v in cols.items():
        where = f"provenance.columns.{key}"
        if key == "time":
            if v is not None and name_problem(v):
                raise _fail(name, where, f"must be a column name, got {v!r:.40}.")
            continue
        if not isinstance(v, list):
            raise _fail(name, where, f"must be a list of column names, got {type(v).__name__}.")
        for i, c in enumerate(v):
            why = name_problem(c)
            if why:
                raise _fail(name, f"{where}[{i}]", f"{why}.")
    return prov


def _used_kinds(section: Any) -> set[str]:
    """Every name a section stores under a ``"kind"`` key (its terms' and structures')."""
    found: set[str] = set()
    stack = [section]
    while stack:
        node = stack.pop()
        if isinstance(node, dict):
            if isinstance(node.get("kind"), str):
                found.add(node["kind"])
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)
    return found


def replaced_in(section: dict[str, Any]) -> dict[str, dict[str, str]]:
    """The replaced built-in kinds that ``section`` uses, with their replacements' origins."""
    used = _used_kinds(section)
    out = {}
    for what, names in replacements().items():
        mine = {k: v for k, v in names.items() if k in used}
        if mine:
            out[what] = mine
    return out


def check_replaced(doc: dict[str, Any], name: str) -> None:
    """Refuse a file whose kinds compute something else here than where it was saved."""
    recorded = doc.get("replaced", {})
    if not isinstance(recorded, dict) or not all(
        isinstance(v, dict) and all(isinstance(o, str) for o in v.values())
        for v in recorded.values()
    ):
        raise _fail(name, "'replaced'", "must map registries to {kind: origin} objects.")
    here = replaced_in(doc["model"])
    for what in sorted(set(recorded) | set(here)):
        saved, now = recorded.get(what, {}), here.get(what, {})
        for kind in sorted(set(saved) | set(now)):
            if saved.get(kind) == now.get(kind):
                continue
            then = f"replaced by {saved[kind]}" if kind in saved else "built in"
            there = f"replaced by {now[kind]}" if kind in now else "built in"
            raise ModelFileError(
                f"{name}: its {what} {kind!r} was {then} when it was saved, but here it is "
                f"{there}; it would compute something else. Register the same {what} "
                f"(replace=True), or unregister the replacement, to read it."
            )


def check_envelope(doc: dict[str, Any], name: str) -> None:
    """Check ``diagnostics``, ``provenance`` and ``replaced`` in place (absent ones: ``{}``)."""
    doc["diagnostics"] = check_diagnostics(doc.get("diagnostics", {}), name)
    doc["provenance"] = check_provenance(doc.get("provenance", {}), name)
    check_replaced(doc, name)
