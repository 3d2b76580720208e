"""Memory budgets: what the machine has free, and refusals before anything large is allocated."""

from __future__ import annotations

import os

from ..exceptions import DataError

__all__ = ["available_memory", "check_budget"]

#: The share of the free memory one array plan may take: the rest is for the
#: temporaries of the arithmetic and for everything else running.
SHARE = 0.5


def available_memory() -> int | None:
    """Bytes of memory available to allocate, from /proc/meminfo or sysconf."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_budget(need: float, what: str, remedy: str) -> None:
    """Refuse, with one line, a plan of ``need`` bytes beyond `SHARE` of the free memory.

    ``what`` says what the bytes are for, ``remedy`` what to change.
    """
    avail = available_memory()
    if avail is not None and need > SHARE * avail:
        raise DataError(
            f"{what} would need about {need / 2**30:.2f} GiB, more than half the "
            f"{avail / 2**30:.2f} GiB free here: {remedy}."
        )
