"""Experiment design: input signals (`signals`) and the choice of samples (`sampling`)."""

from . import sampling, signals

__all__ = ["sampling", "signals"]
