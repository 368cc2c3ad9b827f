"""Checks every text, enumeration, CRS and number of a request passes before octonav uses it.

PostgreSQL refuses NUL in text and NaN/Infinity in JSON, Python's ``str.isdigit`` accepts ``"²"`` that
``int`` then refuses, ``json.loads`` recurses once per nesting level and accepts ``NaN``: each of these
used to reach the database or the interpreter as a server error. Here they become
:class:`~app.errors.InvalidConfig` (422) with the field's name.
"""

from __future__ import annotations

import json
import math
import re
import unicodedata
from typing import Annotated, Any

from pydantic import AfterValidator, Field

from app.errors import InvalidConfig

#: largest coordinate a request may send [m]: beyond every projected CRS (about 2e7 m) by far, and small
#: enough that sums and products of a few of them stay finite
MAX_COORDINATE_M = 1e9
#: deepest nesting of a JSON form field (the pipeline config is two levels: group, parameter)
MAX_JSON_DEPTH = 8
#: longest JSON form field [characters]
MAX_JSON_CHARS = 64 * 1024
#: longest client file name kept as metadata [characters]
MAX_FILENAME_CHARS = 255
_ASCII_INT = re.compile(r"[0-9]{1,18}")


def _is_unsafe(char: str) -> bool:
    """Control characters (NUL, escapes, ...) and lone surrogates, which UTF-8 cannot encode."""
    return unicodedata.category(char) in ("Cc", "Cs")


def clean_text(value: str, *, field: str, max_chars: int) -> str:
    """``value`` when it has 1 to ``max_chars`` characters and no control character or lone surrogate.

    Raises
    ------
    InvalidConfig
        Anything else.
    """
    if not 0 < len(value) <= max_chars:
        raise InvalidConfig(f"{field} must have 1 to {max_chars} characters")
    if any(_is_unsafe(char) for char in value):
        raise InvalidConfig(f"{field} must not contain control characters (NUL, escapes, line breaks)")
    return value


def metadata_text(value: str | None, *, max_chars: int = MAX_FILENAME_CHARS) -> str | None:
    """Client metadata kept as it came (a file name), with unsafe characters replaced by U+FFFD and cut to
    ``max_chars``: it is shown back, never refused, never used as a path."""
    if value is None:
        return None
    return "".join("\ufffd" if _is_unsafe(char) else char for char in value[:max_chars])


def ascii_int(value: str, *, field: str) -> int:
    """An integer written in ASCII digits (``"67"``; not ``"²"``, ``"٦٧"`` or 5000 digits).

    Raises
    ------
    InvalidConfig
        Anything else.
    """
    if not _ASCII_INT.fullmatch(value):
        raise InvalidConfig(f"{field} must be a whole number in ASCII digits, got {value[:40]!r}")
    return int(value)


def finite_number(value: str, *, field: str) -> float:
    """A finite number within :data:`MAX_COORDINATE_M` of zero, from text.

    Raises
    ------
    InvalidConfig
        Not a number, NaN, infinite or too large.
    """
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not math.isfinite(number) or abs(number) > MAX_COORDINATE_M:
        raise InvalidConfig(f"{field} must be a finite number, got {value[:40]!r}")
    return number


def _refuse_constant(name: str) -> float:
    raise InvalidConfig(f"{name} is not a JSON number; send finite numbers")


def json_field(text: str, *, field: str) -> Any:
    """Parse a JSON form field: at most :data:`MAX_JSON_CHARS` characters and :data:`MAX_JSON_DEPTH`
    levels, finite numbers only.

    Raises
    ------
    InvalidConfig
        Anything else.
    """
    if len(text) > MAX_JSON_CHARS:
        raise InvalidConfig(f"{field} must have at most {MAX_JSON_CHARS} characters")
    # nesting is bounded before parsing, so the parser's recursion never nears the interpreter's limit
    if _bracket_depth(text) > MAX_JSON_DEPTH:
        raise InvalidConfig(f"{field} nests more than {MAX_JSON_DEPTH} levels")
    try:
        value = json.loads(text, parse_constant=_refuse_constant)
    except json.JSONDecodeError as exc:
        raise InvalidConfig(f"{field} is not valid JSON: {exc.msg}") from exc
    except (ValueError, RecursionError) as exc:  # e.g. an integer of 5000 digits
        raise InvalidConfig(f"{field} is not usable JSON: {exc}") from exc
    floats = [v for v in _leaves(value) if isinstance(v, float)]
    if not all(math.isfinite(v) for v in floats):
        raise InvalidConfig(f"{field} holds a number too large to be finite")
    return value


def _bracket_depth(text: str) -> int:
    """Upper bound of the nesting depth of JSON ``text`` (brackets inside strings count too)."""
    depth = deepest = 0
    for char in text:
        if char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth -= 1
    return deepest


def _leaves(node: Any) -> list[Any]:
    out, stack = [], [node]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
        else:
            out.append(item)
    return out


def _no_control(value: str) -> str:
    if any(_is_unsafe(char) for char in value):
        raise ValueError("must not contain control characters")
    return value


#: text of a JSON body: no control characters or lone surrogates
SafeText = Annotated[str, AfterValidator(_no_control)]
#: a coordinate of a JSON body [m]: finite and within MAX_COORDINATE_M
Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M, allow_inf_nan=False)]
