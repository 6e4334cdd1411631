"""The building blocks of every subcommand's parser: the program's name, the parser, numbers.

A bad value or option becomes one line ``fenics-membrane: error: ...`` (exit status 2).
"""

from __future__ import annotations

import argparse
import re

from ..errors import InputError

PROG = "fenics-membrane"


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose error is an InputError, and to which -1e-6 is a number."""

    def __init__(self, *args, **kwargs):
        """As ArgumentParser's; a value such as -1e-6 is a (negative) number, not an option."""
        super().__init__(*args, **kwargs)
        # argparse itself takes only -1 and -.5 for numbers
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.IGNORECASE
        )

    def error(self, message):
        """Raise the message as an InputError: one line, exit 2 (argparse adds the usage)."""
        # argparse quotes the choices on Python 3.11 but not on 3.13: print them one way
        message = re.sub(
            r"\(choose from (.*)\)",
            lambda m: "(choose from " + m.group(1).replace("'", "") + ")",
            message,
        )
        raise InputError(message)


def coarse_level_value(text: str) -> int | str:
    """The argparse type of ``phase-diagram --coarse-level``: an integer, 'auto' or 'none'."""
    if text in ("auto", "none"):
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer, auto or none: {text!r}") from None


def number(kind):
    """The argparse type of an int or float option: 'not an integer: 'x'' on a bad value.

    Args:
        kind: ``int`` or ``float``.
    """
    what = "an integer" if kind is int else "a number"

    def conv(text):
        try:
            return kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {what}: {text!r}") from None

    return conv
