"""Reading scene and plan files as text: decode errors and nesting named in one line."""

from __future__ import annotations

import codecs
import json
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from microdex.budgets import active
from microdex.errors import InputError

_STRINGS = {
    # strings and comments, whose brackets do not nest
    "json": re.compile(r'"(?:[^"\\]|\\.)*"?'),
    "toml": re.compile(r'"""[\s\S]*?(?:"""|$)|\'\'\'[\s\S]*?(?:\'\'\'|$)'
                       r'|"(?:[^"\\\n]|\\.)*"?|\'[^\'\n]*\'?|#[^\n]*'),
}


MAX_INPUT_BYTES = 256 << 20  # a plan at the samples budget is ~100 MB of JSON
MAX_DIGITS = 30
"""Longest integer literal accepted in JSON (a float has 17 significant digits)."""


def read_text(path: str | Path) -> str:
    """The UTF-8 text of a file; unreadable, compressed, binary or other encodings are an
    InputError naming the file."""
    p = Path(path)
    try:
        # a named pipe opens at once (not blocking until a writer comes: none may), then
        # reads as usual: what a writer sends, or nothing if none has it open
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb") as f:  # bounded: /dev/zero must not fill the memory
            data = f.read(MAX_INPUT_BYTES + 1)
    except OSError as e:
        raise InputError(str(p), None, f"cannot be read (cannot read the file: "
                                       f"{e.strerror or e})") from None
    except ValueError:  # open() refuses a NUL byte, which no file name holds
        raise InputError("file name", str(p), "holds a NUL byte: no file is named so") from None
    if len(data) > MAX_INPUT_BYTES:
        raise InputError(str(p), None, f"is larger than {MAX_INPUT_BYTES >> 20} MiB, the "
                                       f"most an input file may hold")
    if data.startswith(b"\x1f\x8b"):
        raise InputError(str(p), None, "is gzip-compressed: decompress it first")
    if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise InputError(str(p), None, "is UTF-16 text: save it as UTF-8")
    if b"\x00" in data:
        raise InputError(str(p), None, "is binary, not UTF-8 text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(str(p), None, f"is not UTF-8 text (byte 0x{data[e.start]:02x} at "
                                       f"offset {e.start})") from None
    return text.removeprefix("\ufeff")


def path_text(path: str | Path) -> str:
    """A file name as UTF-8 text, for the files that record it: a byte of the name that is
    not UTF-8 (Python's surrogate escape) is written `\\xNN` (b"sc\\xffene.toml" could not
    be encoded: the campaign stopped with a traceback)."""
    return os.fsencode(path).decode("utf-8", "backslashreplace")


def read_json(path: str | Path) -> Any:
    """A JSON file read as every input file is (`read_text`), nested within the `depth`
    budget, no integer beyond MAX_DIGITS digits; malformed JSON raises
    json.JSONDecodeError, for the caller to name the file's role."""
    text = read_text(path)
    check_nesting(text, str(path), "json")
    return json.loads(text, parse_int=integer_parser(str(path)))


def integer_parser(where: str) -> Callable[[str], int]:
    """A `parse_int` for json.loads that refuses, naming `where`, a literal longer than
    MAX_DIGITS digits (Python's int() refuses 4300 with a ValueError, slowly)."""
    def parse(text: str) -> int:
        if len(text.lstrip("-")) > MAX_DIGITS:
            raise InputError(where, None, f"holds an integer of {len(text)} digits: beyond "
                                          f"{MAX_DIGITS} digits no number is meaningful")
        return int(text)
    return parse


def nesting_depth(text: str, syntax: str) -> int:
    """The deepest nesting of [] and {} in JSON or TOML text, outside strings and comments;
    in TOML, or the most parts of a dotted key (`a.b.c`: 3), if more: tomllib's time is
    quadratic in them (20,000 parts: 16 s)."""
    bare = _STRINGS[syntax].sub("", text).encode("utf-8", "replace")
    b = np.frombuffer(bare, dtype=np.uint8)
    step = (np.isin(b, (ord("["), ord("{"))).astype(np.int64)
            - np.isin(b, (ord("]"), ord("}"))))
    brackets = int(np.cumsum(step).max(initial=0))
    return max(brackets, _dotted_parts(b)) if syntax == "toml" else brackets


_KEY_BYTES = np.zeros(256, dtype=bool)
_KEY_BYTES[np.frombuffer(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                         b"0123456789_- \t.", dtype=np.uint8)] = True


def _dotted_parts(bare: np.ndarray) -> int:
    """The most dot-separated parts in a run of bare-key characters, spaces and dots of
    TOML text without its strings (a quoted key part is gone, its dots remain); a float's
    one dot counts 2, as `a.b` does."""
    run = np.cumsum(~_KEY_BYTES[bare])  # a new run at every other character
    dots = np.bincount(run, weights=bare == ord("."))
    return int(dots.max(initial=0)) + 1


def check_nesting(text: str, where: str, syntax: str) -> None:
    """Refuse text nested deeper than the `depth` budget, before a parser recurses into it."""
    depth = nesting_depth(text, syntax)
    if depth > active().depth:
        raise active().refuse("depth", depth, f"{where} (brackets or a dotted key nested "
                                               f"{depth} deep)")
