# SPDX-License-Identifier: GPL-3.0-or-later
"""Validation of the numbers a user gives: weights, smoothness, counts, sizes.

One helper, :func:`require_finite`, that the core entry points, the verbs
and the operators share (the services' options objects through
:func:`check_numbers`), so every option is refused the same way: an
:class:`OptionError` naming the option, the value and what it must be. A
NaN never passes (it fails every comparison, so ``value <= 0`` alone lets it
through), nor does an infinity, a bool or a string.
"""

import dataclasses
import numbers

import numpy as np

from .errors import InputError

__all__ = ["OptionError", "require_finite", "Number", "check_numbers"]


class OptionError(InputError):
    """A number option that is not a number, not finite, out of range or not whole."""


def _show(number):
    """A number as the user typed it: ``1e+308``, ``nan``, ``3``."""
    return repr(int(number)) if isinstance(number, (numbers.Integral, np.integer)) \
        else repr(float(number))


def _limit(number):
    """A bound as written: 1048574, not 1.04857e+06; 0.01 as it is."""
    whole = float(number).is_integer() and abs(number) < 1e15
    return str(int(number)) if whole else f"{number:g}"


def _bound(low, high, low_open, high_open):
    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {_limit(low)}")
    if high is not None:
        parts.append(f"{'<' if high_open else '<='} {_limit(high)}")
    return " and ".join(parts)


def require_finite(value, name, low=None, high=None, *, low_open=False, high_open=False,
                   integer=False):
    """The value, checked: a finite number (or array of them) within bounds.

    Parameters
    ----------
    value : number or array_like of numbers
    name : str
        The option as the user knows it (``"--smoothness"``, ``"weights"``,
        ``"samples"``); it starts every message.
    low, high : float, optional
        Bounds, inclusive unless ``low_open`` / ``high_open``.
    integer : bool
        The value must be a whole number (``3`` or ``3.0``, not ``2.5``).

    Returns
    -------
    float, int, or float64 / int64 ndarray
        ``int`` (or an int64 array) when ``integer``, else ``float`` (or a
        float64 array), so the caller uses what was checked.

    Raises
    ------
    OptionError
        Naming the option, the value (the first bad entry of an array) and
        the problem.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    try:
        kind = np.asarray(value).dtype.kind
    except ValueError:  # a ragged list
        raise OptionError(f"{name} {value!r}: not a list of numbers") from None
    scalar = np.ndim(value) == 0
    if scalar and (isinstance(value, (bool, np.bool_))
                   or not isinstance(value, (numbers.Real, np.number))):
        raise OptionError(f"{name} {value!r}: not a number")
    if kind not in "iuf":
        raise OptionError(f"{name} {value!r}: not a list of numbers")
    array = np.asarray(value, dtype=np.float64)

    def fail(problem):
        if scalar:
            raise OptionError(f"{name} {_show(value)}: {problem}")
        first = np.unravel_index(int(np.flatnonzero(bad)[0]), array.shape)
        at = first[0] if len(first) == 1 else tuple(int(i) for i in first)
        raise OptionError(f"{name}: entry {at} is {_show(array[first])}: {problem}")

    bad = ~np.isfinite(array)
    if bad.any():
        fail("must be a finite number")
    with np.errstate(invalid="ignore"):
        bad = np.zeros(array.shape, dtype=bool)
        if low is not None:
            bad |= array <= low if low_open else array < low
        if high is not None:
            bad |= array >= high if high_open else array > high
    if bad.any():
        fail(f"must be {_bound(low, high, low_open, high_open)}")
    if integer:
        bad = array != np.round(array)
        if bad.any():
            fail("must be a whole number")
        if scalar:
            return int(array)
        return array.astype(np.int64)
    return float(array) if scalar else array


@dataclasses.dataclass(frozen=True)
class Number:
    """What one number option must be, for :func:`check_numbers`.

    Attributes
    ----------
    low, high : float, optional
        Bounds, inclusive unless ``low_open`` / ``high_open``.
    integer : bool
        A whole number.
    optional : bool
        ``None`` is allowed (the option's "not given").
    """

    low: float = None
    high: float = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    optional: bool = False


def check_numbers(options, rules, name=str):
    """A dataclass of options with its number fields checked by :func:`require_finite`.

    The one check every options object of the services runs (a verb builds
    the object from its arguments, an operator from its settings), so the
    command line and the panel refuse a number the same way.

    Parameters
    ----------
    options : dataclass instance
    rules : dict of str -> Number
        Field name to what it must be.
    name : callable
        ``name(field)`` is what the message calls the field (``--max-angle``
        on the command line, ``max_angle`` elsewhere).

    Returns
    -------
    dataclass instance
        ``options`` with each checked field as the plain ``int`` or ``float``
        :func:`require_finite` gives (a copy; ``options`` itself when nothing
        changed).

    Raises
    ------
    OptionError
        Naming the option, its value and what it must be.
    """
    checked = {}
    for field, rule in rules.items():
        value = getattr(options, field)
        if value is None and rule.optional:
            continue
        checked[field] = require_finite(value, name(field), rule.low, rule.high,
                                        low_open=rule.low_open, high_open=rule.high_open,
                                        integer=rule.integer)
    changed = {k: v for k, v in checked.items()
               if type(v) is not type(getattr(options, k)) or v != getattr(options, k)}
    return dataclasses.replace(options, **changed) if changed else options
