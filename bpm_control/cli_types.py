"""Argument types of the command line: each refuses a bad value before any work, naming it."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from typing import Any, NoReturn

MAX_SEED = 2**32 - 1  # numpy's SeedSequence takes more, torch's manual_seed does not
MAX_SEEDS = 1000  # campaign seeds: more is a typo (each is a full set of runs)
MAX_DEGREE = 7
MAX_JOINT = 7


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's defaults formatter, silent where there is no default to show (a required argument,
    a flag that is off, a default of None that the help text explains)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.required or action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """argparse with one error line, `bpm-control: error: ...`, and exit status 2; `--help` shows
    every flag's default."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        print(f"bpm-control: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def count(minimum: int, maximum: int | None = None) -> Callable[[str], int]:
    """An integer in [minimum, maximum]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum or (maximum is not None and value > maximum):
            bound = f"≥ {minimum}" if maximum is None else f"in {minimum}..{maximum}"
            raise argparse.ArgumentTypeError(f"must be {bound}, got {text}")
        return value

    return parse


seed = count(0, MAX_SEED)


def fault_spec(text: str) -> str:
    """A fault string that parses (e.g. frozen:2 or offset:3@45; 'none' for the healthy arm)."""
    from bpm_control.models.faults import FaultSet

    try:
        FaultSet.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _numbers(text: str, high: int, what: str) -> list[int]:
    """'1-4' or '1,2': integers in 1..high, a range low to high; `what` names them in errors."""
    try:
        if "-" in text:
            lo, hi = (int(t) for t in text.split("-", 1))
            values = list(range(lo, hi + 1))
            if lo > hi:
                raise argparse.ArgumentTypeError(f"range {text!r} runs backwards (write {hi}-{lo})")
        else:
            values = [int(t) for t in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected e.g. 1-4 or 1,2, got {text!r}") from None
    bad = [d for d in values if not 1 <= d <= high]
    if bad:
        raise argparse.ArgumentTypeError(f"{what} must be 1..{high}, got {bad[0]} (in {text!r})")
    return values


def degrees(text: str) -> list[int]:
    """'1-4' or '1,2': fault degrees (how many joints fail at once) in 1..7."""
    return _numbers(text, MAX_DEGREE, "fault degree")


def joints(text: str) -> list[int]:
    """'1-7' or '2,4': joint numbers, 1..7 from the base (the gripper cannot fail)."""
    return _numbers(text, MAX_JOINT, "joint")


def seconds(text: str) -> float:
    """A finite duration ≥ 0 in seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be finite and ≥ 0 s, got {text}")
    return value


def fault_list(text: str) -> list[str]:
    """Comma-separated single fault specs, e.g. 'offset:4@45,frozen:3' (each one prior)."""
    parts = [p.strip() for p in text.split(",")]
    if not all(parts):
        raise argparse.ArgumentTypeError(f"empty fault spec in {text!r}")
    return [fault_spec(p) for p in parts]


def mode_list(text: str) -> list[str]:
    """Comma-separated fault modes, e.g. 'frozen,offset'."""
    from bpm_control.models.faults import check_modes

    try:
        return check_modes([p.strip() for p in text.split(",")])
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
