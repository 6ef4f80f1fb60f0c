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
MAX_TOML_BYTES = 16 << 20
"""Largest scene or campaign file (TOML): a scene is kilobytes, one of 20,000 vertices
0.7 MB (a 200 MB one took 22 s and 5.3 GB to read, then was used)."""
MAX_SMALL_JSON_BYTES = 16 << 20
"""Largest calibration or grid positions file (JSON): 3 fingers x 10,000 points is 3 MB."""
CHUNK_BYTES = 1 << 20
"""Bytes of text the nesting check counts at a time (its memory, a few times this)."""
MAX_DIGITS = 30
"""Longest integer literal accepted in JSON (a float has 17 significant digits)."""


def read_text(path: str | Path, max_bytes: int = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of a file of at most `max_bytes`; unreadable, larger, compressed,
    binary or other encodings are an InputError naming the file."""
    p = Path(path)
    try:
        # a named pipe opens at once (not blocking until a writer comes: none may), then
        # reads as usual: what a writer sends, or nothing if none has it open
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb") as f:  # bounded: /dev/zero must not fill the memory
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise InputError(str(p), None, f"cannot be read (cannot read the file: "
                                       f"{e.strerror or e})") from None
    except ValueError:  # open() refuses a NUL byte, which no file name holds
        raise InputError("file name", str(p), "holds a NUL byte: no file is named so") from None
    if len(data) > max_bytes:
        raise InputError(str(p), None, f"is larger than {max_bytes >> 20} MiB, the most "
                                       "such an input file may hold")
    return decode_text(data, str(p))


def decode_text(data: bytes, where: str) -> str:
    """`data` as UTF-8 text (a leading BOM dropped); compressed, binary or other encodings
    are an InputError naming `where`."""
    if data.startswith(b"\x1f\x8b"):
        raise InputError(where, None, "is gzip-compressed: decompress it first")
    if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise InputError(where, None, "is UTF-16 text: save it as UTF-8")
    if b"\x00" in data:
        raise InputError(where, None, "is binary, not UTF-8 text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(where, None, f"is not UTF-8 text (byte 0x{data[e.start]:02x} at "
                                      f"offset {e.start})") from None
    return text.removeprefix("\ufeff")


def path_text(path: str | Path) -> str:
    """A file name as UTF-8 text, for the files that record it: a byte of the name that is
    not UTF-8 (Python's surrogate escape) is written `\\xNN` (b"sc\\xffene.toml" could not
    be encoded: the campaign stopped with a traceback)."""
    return os.fsencode(path).decode("utf-8", "backslashreplace")


def read_json(path: str | Path, max_bytes: int = MAX_INPUT_BYTES) -> Any:
    """A JSON file read as every input file is (`read_text`, at most `max_bytes`), nested
    within the `depth` budget, no integer beyond MAX_DIGITS digits; malformed JSON raises
    json.JSONDecodeError, for the caller to name the file's role."""
    text = read_text(path, max_bytes)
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


def nesting_depth(text: str, syntax: str, *, chunk: int = CHUNK_BYTES) -> int:
    """The deepest nesting of [] and {} in JSON or TOML text, outside strings and comments;
    in TOML, or the most parts of a dotted key (`a.b.c`: 3), if more: tomllib's time is
    quadratic in them (20,000 parts: 16 s). Counted `chunk` bytes at a time (an array of
    int64 per byte took 3.5 GB for 200 MB of text)."""
    bare = _STRINGS[syntax].sub("", text).encode("utf-8", "replace")
    depth = deepest = 0
    dots = most_dots = 0  # the dots of the bare-key run open at the chunk's end, the most
    for start in range(0, len(bare), chunk):
        b = np.frombuffer(bare, dtype=np.uint8, count=min(chunk, len(bare) - start),
                          offset=start)
        marks = b[_BRACKETS[b]]  # the brackets only: their steps and running depth
        levels = depth + np.cumsum(np.where(_OPENING[marks], 1, -1))
        deepest = max(deepest, int(levels.max(initial=0)))
        depth = int(levels[-1]) if levels.size else depth
        if syntax == "toml":
            dots, most = _dotted_dots(b, dots)
            most_dots = max(most_dots, most)
    return max(deepest, most_dots + 1) if syntax == "toml" else deepest


_OPENING = np.zeros(256, dtype=bool)
_OPENING[[ord("["), ord("{")]] = True
_BRACKETS = _OPENING.copy()
_BRACKETS[[ord("]"), ord("}")]] = True
_KEY_BYTES = np.zeros(256, dtype=bool)
_KEY_BYTES[np.frombuffer(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                         b"0123456789_- \t.", dtype=np.uint8)] = True


def _dotted_dots(bare: np.ndarray, carried: int) -> tuple[int, int]:
    """In a chunk of TOML text without its strings, the dots of each run of bare-key
    characters, spaces and dots (a quoted key part is gone, its dots remain; a float's one
    dot counts as `a.b`'s), the first run continuing one with `carried` dots: (the dots of
    the run open at the chunk's end, the most of any run)."""
    run = np.cumsum(~_KEY_BYTES[bare])  # a new run at every other character
    dots = np.bincount(run, weights=bare == ord("."))
    dots[0] += carried
    return int(dots[-1]), int(dots.max(initial=0))


def check_nesting(text: str, where: str, syntax: str) -> None:
    """Refuse text nested deeper than the `depth` budget, before a parser recurses into it."""
    depth = nesting_depth(text, syntax)
    if depth > active().depth:
        raise active().refuse("depth", depth, f"{where} (brackets or a dotted key nested "
                                               f"{depth} deep)")
