"""Size-based rotation into numbered files, shared by the capture recorder and the tlog writer.

Both never overwrite a file: they write to the first free name of ``FILE``, ``STEM.1.SUFFIX``,
``STEM.2.SUFFIX``, ... and, when a file would grow past its rotation size, go on in the next free
name. A size is given as on the command line (``--record-max-size``, ``--tlog-max-size``, the
[record] keys): bytes, or ``500k``, ``64M``, ``1G``; 0 means no rotation.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, BinaryIO

# The sizes are the configuration's too ([record]): parsed in navbridge/sizes.py.
from navbridge.sizes import DEFAULT_MAX_BYTES, parse_size


def numbered(path: Path, n: int) -> Path:
    """``flight.navcap`` -> ``flight.navcap`` (0), ``flight.1.navcap`` (1), ..."""
    if n == 0:
        return path
    return path.with_name(f"{path.stem}.{n}{path.suffix}")


def open_new(path: Path, n: int, **kwargs: Any) -> tuple[BinaryIO, Path, int]:
    """The first of ``numbered(path, n)``, ``numbered(path, n + 1)``, ... that does not exist,
    created and open for writing (``open``'s ``kwargs``); its name; the number to try next."""
    while True:
        candidate = numbered(path, n)
        n += 1
        try:
            # "x": never overwrite, e.g. the previous flight's file after a restart.
            file = open(candidate, "xb", **kwargs)  # noqa: SIM115 (the caller closes it)
        except FileExistsError:
            continue
        return file, candidate, n


def add_rotation_argument(
    parser: argparse.ArgumentParser,
    flag: str,
    default: int | None = DEFAULT_MAX_BYTES,
    default_help: str = "64M",
    what: str = "capture file",
) -> None:
    """The rotation flag. ``navbridge run`` passes ``default=None``: its default is the
    configuration's [record] key, which the flag overrides only when given."""
    parser.add_argument(
        flag,
        type=lambda text: _size_arg(text, f"a {what}"),
        default=default,
        metavar="SIZE",
        help=f"start a new {what} (FILE.1, FILE.2, ...) when one reaches SIZE, "
        f"e.g. 500k, 64M, 1G; 0 = never (default {default_help})",
    )


def _size_arg(text: str, what: str) -> int:
    try:
        return parse_size(text, what)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
