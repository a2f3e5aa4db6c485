"""Strict checks of user-supplied values, shared by every config and reader.

A bool is not a number, a float is not an integer, a number is finite, and a string is never
converted: a value that is not what its field asks for raises :class:`ConfigError` naming the
field, its value and what is allowed.
"""

from __future__ import annotations

import math
import os
from collections.abc import Collection

from midas.errors import ConfigError


def is_finite_number(value: object) -> bool:
    """Whether ``value`` is an int or a float (not a bool) that a float holds finitely (an
    integer like 10⁴⁰⁰ is not: it overflows)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def require_int(name: str, value: object, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int, if it is one (not a bool) within [low, high]."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{name} must be an integer, got {short_repr(value)}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise ConfigError(
            f"{name} must be an integer in {_bounds(low, high)}, got {short_repr(value)}"
        )
    return value


def require_number(
    name: str, value: object, low: float | None = None, high: float | None = None
) -> float:
    """``value`` as a float, if it is a finite real number (an int or a float, not a bool)
    within [low, high]."""
    if not is_finite_number(value):
        raise ConfigError(f"{name} must be a finite number, got {short_repr(value)}")
    assert isinstance(value, int | float)
    if (low is not None and value < low) or (high is not None and value > high):
        raise ConfigError(f"{name} must be a number in {_bounds(low, high)}, got {value!r}")
    return float(value)


def require_positive(name: str, value: object) -> float:
    """``value`` as a float, if it is a finite number > 0."""
    v = require_number(name, value)
    if v <= 0:
        raise ConfigError(f"{name} must be a positive number, got {value!r}")
    return v


def require_bool(name: str, value: object) -> bool:
    """``value``, if it is True or False (not 0, 1 or a string)."""
    if not isinstance(value, bool):
        raise ConfigError(f"{name} must be true or false, got {value!r}")
    return value


def is_version(value: object, readable: Collection[int]) -> bool:
    """Whether ``value`` is one of the format versions ``readable``, as an int (``true`` and
    ``1.0`` equal 1 in Python, but are not a version)."""
    return type(value) is int and value in readable


def short_repr(value: object) -> str:
    """``repr(value)``, shortened for messages (a hostile value may be huge)."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**30 else "a huge integer"
    return text if len(text) <= 80 else text[:77] + "..."


def _bounds(low: float | None, high: float | None) -> str:
    lo = "−∞" if low is None else f"{low}"
    hi = "∞" if high is None else f"{high}"
    return f"[{lo}, {hi}]"


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity set where the platform has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def require_threads(name: str, value: object, low: int = 1) -> int:
    """``value`` as a thread count in [low, the usable CPUs]: more threads than CPUs only slow a
    run, and far more make torch's and numba's thread pools abort or crash."""
    count = require_int(name, value, low)
    cpus = usable_cpus()
    if count > cpus:
        raise ConfigError(
            f"{name} must be at most {cpus} (the CPUs this process may use), got {count}"
        )
    return count


def memory_bytes() -> tuple[int, int] | None:
    """(total, available) memory of this machine, bytes (``/proc/meminfo``); None where it cannot
    be read (not Linux)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            fields = dict(line.split(":", 1) for line in fh if ":" in line)
        total = int(fields["MemTotal"].split()[0]) * 1024
        available = int(fields.get("MemAvailable", fields["MemTotal"]).split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return None
    return total, available


def require_memory(what: str, needed: int, *, touched: bool = True) -> None:
    """Refuse, before allocating, a structure of ``needed`` bytes that this machine cannot hold:
    more than its available memory when the whole of it is written at once (``touched``), more
    than its total memory otherwise (arrays filled as a run goes, such as a replay buffer).

    Raises:
        ConfigError: naming ``what``, the bytes it needs and the machine's.
    """
    memory = memory_bytes()
    if memory is None:
        return
    total, available = memory
    limit, kind = (available, "available") if touched else (total, "total")
    if needed > limit:
        raise ConfigError(
            f"{what} needs {needed / 2**30:,.1f} GiB, more than this machine's {kind} memory "
            f"({limit / 2**30:,.1f} GiB)"
        )
