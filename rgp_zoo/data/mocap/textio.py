"""Reading mocap files as text, with byte-level problems reported by line.

Also the one strict number parser of the ASF/AMC readers: Python's ``float`` takes
``1_000`` (as 1000.0), ``nan``, ``inf``, ``Infinity`` and non-ASCII digits; a
mocap value must be a plain ASCII decimal (``-12.5``, ``.5``, ``3e-05``) and finite.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from pathlib import Path

from rgp_zoo.data.mocap.errors import MocapFormatError

__all__ = [
    "decode_text",
    "number_problem",
    "parse_number",
    "plain_decimals",
    "read_text",
    "strip_bom",
]

_BOM = "\ufeff"
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
_INFINITE = re.compile(r"[+-]?inf(?:inity)?\Z", re.IGNORECASE)
# Characters a plain decimal may contain (and the space that joins tokens): a token
# made only of these that float() accepts is a plain decimal (no '_', no letters of
# nan/inf, no non-ASCII digits).
_DECIMAL_CHARS = b"0123456789eE+-. "


def strip_bom(text: str) -> str:
    """``text`` without a leading UTF-8 byte-order mark (U+FEFF), if it has one."""
    return text[1:] if text.startswith(_BOM) else text


def decode_text(data: bytes, source: str | Path = "<bytes>") -> str:
    """Decode the bytes of an ASF/AMC file (UTF-8, LF or CRLF, optional BOM).

    A leading UTF-8 byte-order mark (as some Windows editors write) is dropped.

    Raises:
        MocapFormatError: empty input, a UTF-16/32 byte-order mark, NUL bytes or
            invalid UTF-8 (binary garbage), with the line of the first bad byte.

    """
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    if data[:4] in (b"\xff\xfe\x00\x00", b"\x00\x00\xfe\xff") or data[:2] in (
        b"\xff\xfe",
        b"\xfe\xff",
    ):
        raise MocapFormatError(
            source,
            1,
            "UTF-16/UTF-32 byte-order mark at start of file; save it as UTF-8 or ASCII",
        )
    if not data.strip():
        raise MocapFormatError(source, None, "empty file")
    nul = data.find(b"\x00")
    if nul >= 0:
        raise MocapFormatError(
            source,
            data.count(b"\n", 0, nul) + 1,
            f"binary data (NUL byte at offset {nul}); not an ASF/AMC text file",
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise MocapFormatError(
            source,
            data.count(b"\n", 0, e.start) + 1,
            f"binary data (byte 0x{data[e.start]:02x} at offset {e.start} is not "
            "UTF-8); not an ASF/AMC text file",
        ) from None


def read_text(path: str | Path) -> str:
    """Read and decode a mocap file (see :func:`decode_text`)."""
    path = Path(path)
    return decode_text(path.read_bytes(), path)


def number_problem(tok: str, *, allow_inf: bool = False) -> str | None:
    """Why ``tok`` is not an acceptable mocap number, or ``None`` if it is.

    Args:
        tok: one whitespace-free token.
        allow_inf: accept ``inf``/``-inf`` (ASF ``limits`` use them for "no limit").

    """
    if _NUMBER.match(tok):
        if math.isfinite(float(tok)):
            return None
        return f"non-finite value {tok!r} (overflows to infinity)"
    if allow_inf and _INFINITE.match(tok):
        return None
    if "_" in tok and _NUMBER.match(tok.replace("_", "")):
        return f"digit-group underscore in value {tok!r}"
    lowered = tok.lower().lstrip("+-")
    if lowered in ("nan", "inf", "infinity"):
        return f"non-finite value {tok!r}"
    return f"non-numeric value {tok!r}"


def parse_number(
    tok: str,
    source: str | Path,
    line: int | None,
    what: str,
    *,
    allow_inf: bool = False,
) -> float:
    """``tok`` as a float if it is a plain finite decimal, else raise.

    Raises:
        MocapFormatError: ``source:line: {what} has a {problem}`` (underscore,
            nan/inf, overflow, non-numeric).

    """
    problem = number_problem(tok, allow_inf=allow_inf)
    if problem is not None:
        raise MocapFormatError(source, line, f"{what} has a {problem}")
    return float(tok)


def plain_decimals(tokens: Iterable[str]) -> bool:
    """Whether ``tokens`` use only the characters of plain decimals.

    A fast whole-text check (a few ms per 50 000 tokens) for the AMC reader's
    vectorised conversion: tokens that ``float`` (or NumPy) parsed and that pass
    this are plain decimals; when it fails, find the offending token with
    :func:`number_problem`.
    """
    joined = " ".join(tokens)
    return joined.isascii() and not joined.encode("ascii").translate(
        None, _DECIMAL_CHARS
    )
