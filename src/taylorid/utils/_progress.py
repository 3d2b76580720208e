"""Progress of long work: one event a step, to the callback the caller gave.

A fit reports where it is (the order chosen, each candidate's stages, pruning, the
winner) through `say`; nothing is said unless a caller installed a callback with
`progress_to`, so the library stays silent by default. ``progress_to(True)`` prints
one line an event on standard error (`printer`), which is what the command line
shows. Each event is a dict with ``what``, ``elapsed`` (seconds since `progress_to`)
and the labels of the enclosing `labelled` blocks (``candidate``), then its own fields.

Examples
--------
>>> events = []
>>> with progress_to(events.append):
...     with labelled(candidate="linear"):
...         say("stage", stage=1, stages=2, window=160, iterations=12, held_out=0.01)
>>> events[0]["what"], events[0]["candidate"], events[0]["iterations"]
('stage', 'linear', 12)
>>> say("stage", stage=1)  # no callback installed: nothing happens
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TextIO

__all__ = ["label", "labelled", "printer", "progress_to", "say"]

_state: dict[str, Any] = {"callback": None, "t0": 0.0, "labels": {}}


def printer(stream: TextIO | None = None) -> Callable[[dict[str, Any]], None]:
    """A callback that writes one line an event to ``stream`` (standard error)."""

    def show(event: dict[str, Any]) -> None:
        line = describe(event)
        if line:
            print(f"[{event['elapsed']:7.1f} s] {line}", file=stream or sys.stderr, flush=True)

    return show


def describe(e: dict[str, Any]) -> str:
    """One event in words."""
    who = e.get("candidate", "")
    what = e["what"]
    if what == "compiling":
        return (
            f"loading the compiled {e['kernels']} (the first run after install compiles them, "
            "about 40 s each kind; `taylorid compile` does it ahead)"
        )
    if what == "order":
        n = e["n_states"]
        return f"order: {n} state{'s' if n != 1 else ''} (subspace block rows {e['block_rows']})"
    if what == "stage":
        return (
            f"{who}: stage {e['stage']} of {e['stages']}, {e['window']}-sample windows: "
            f"{e['iterations']} iterations, held-out MSE {e['held_out']:.4g}"
        )
    if what == "candidate":
        return f"{who}: refined, held-out MSE {e['held_out']:.4g} ({e['seconds']:.1f} s)"
    if what == "pruning":
        return f"{who}: pruning {e['parameters']}, {'kept' if e['kept'] else 'not kept'}"
    if what == "skipped":
        return f"skipped (the time budget of {e['budget']:g} s is spent): {e['step']}"
    if what == "done":
        return f"chosen: {e['chosen']} ({e['seconds']:.1f} s)"
    return f"{what} {who}".strip()


@contextmanager
def progress_to(callback: Callable[[dict[str, Any]], None] | bool | None) -> Iterator[None]:
    """Send the enclosed work's events to ``callback`` (``True``: `printer`; ``None`` or
    ``False``: keep what an outer block installed)."""
    if callback is None or callback is False:
        yield
        return
    if callback is True:
        callback = printer()
    if not callable(callback):
        raise TypeError(f"progress must be True, False, None or a callable, got {callback!r:.60}.")
    before = dict(_state)
    _state.update(callback=callback, t0=time.perf_counter(), labels={})
    try:
        yield
    finally:
        _state.clear()
        _state.update(before)


@contextmanager
def labelled(**labels: Any) -> Iterator[None]:
    """Add ``labels`` (``candidate=name``) to every event said in the enclosed block."""
    before = _state["labels"]
    _state["labels"] = {**before, **labels}
    try:
        yield
    finally:
        _state["labels"] = before


def label(key: str) -> Any:
    """The enclosing `labelled` blocks' value of ``key`` (None outside them)."""
    return _state["labels"].get(key)


def say(what: str, **fields: Any) -> None:
    """Report one event to the installed callback, if any."""
    callback = _state["callback"]
    if callback is None:
        return
    callback(
        {"what": what, "elapsed": time.perf_counter() - _state["t0"], **_state["labels"], **fields}
    )
