"""What every command's arguments share: the one-line usage error, and the checks of numbers and counts.

Every check raises :class:`~hdc_pin.exceptions.ScenarioError` naming the
flag, which :func:`hdc_pin.cli.main` turns into one line on stderr and exit
code 2.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

from ..exceptions import ScenarioError
from ..options import check_integer


class ArgumentParser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def parse_numbers(
    key: str,
    text: str,
    form: str,
    counts: Sequence[int] | None = None,
    *,
    finite: bool = True,
    minimum: float | None = None,
    positive: bool = False,
) -> tuple[float, ...]:
    """Comma-separated numbers, each finite (and ``>= minimum``, or ``> 0`` with ``positive``).

    ``finite = False`` leaves every value check to the caller (which names the bad value itself).

    Args:
        key: The flag, named in the error.
        text: The flag's value.
        form: What was expected, for the error (``"X,Y,Z in metres"``).
        counts: The allowed numbers of values (None: any).

    Raises:
        ScenarioError: ``key``: not numbers, a wrong count, a value NaN, infinite or out of range.
    """
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ScenarioError(key, f"expected {form}, got {text!r}") from None
    if counts is not None and len(values) not in counts:
        shown = " or ".join(map(str, counts)) if len(counts) <= 3 else f"{min(counts)} to {max(counts)}"
        raise ScenarioError(key, f"expected {shown} numbers ({form}), got {len(values)} in {text!r}")
    if not finite:
        return values
    if not all(math.isfinite(v) for v in values):
        raise ScenarioError(key, f"expected finite numbers ({form}), got {text!r}")
    if positive and not all(v > 0 for v in values):
        raise ScenarioError(key, f"expected finite numbers > 0 ({form}), got {text!r}")
    if minimum is not None and not all(v >= minimum for v in values):
        raise ScenarioError(key, f"expected finite numbers >= {minimum:g} ({form}), got {text!r}")
    return values


def parse_target(text: str, key: str = "--target") -> tuple[float, float, float]:
    """``X,Y,Z`` [m], world frame."""
    return parse_numbers(key, text, "X,Y,Z in metres", (3,))  # type: ignore[return-value]


def check_count(name: str, value: int | None, minimum: int, maximum: int | None = None) -> None:
    """An integer flag within ``[minimum, maximum]`` (None: not given, nothing to check)."""
    if value is not None:
        check_integer(name, value, minimum=minimum, maximum=maximum)


def check_threshold(name: str, value: float | None) -> None:
    """A check's threshold: finite and >= 0 (a NaN would turn its check off)."""
    if value is not None and not (math.isfinite(value) and value >= 0):
        raise ScenarioError(name, f"must be a finite number >= 0, got {value}")


def figure(value: float | None) -> str:
    """A measured figure for a status line (``None``: the replay did not give a finite value)."""
    return "not finite" if value is None else f"{value:.3g}"


def add_compact_flag(parser) -> None:
    """``--compact``: write the plan file in the compact encoding (docs/formats.md, section 4)."""
    parser.add_argument(
        "--compact",
        action="store_true",
        help="write plan files compactly (version 2: the trajectory arrays as delta-filtered, zlib-compressed base64 "
        "float64, exact; every command reads them)",
    )
