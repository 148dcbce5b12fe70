"""What every command shares: user errors as one line on stderr and exit status 2."""

from __future__ import annotations

import functools
import sys

import click

from ..errors import SosBenchError


def _friendly_errors(fn):
    """Print a SosBenchError as one line on stderr and exit 2, without a traceback."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except SosBenchError as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(2)

    return wrapper
