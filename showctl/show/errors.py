"""Error messages of the show loader: one line ``FILE:LINE: field.path: expected ..., got ...``.

:class:`ErrorLog` collects the problems of one file at data paths and turns them into sorted,
de-duplicated lines of one ``ShowFileError`` (up to ``MAX_ERRORS``). :func:`report_pydantic`
translates pydantic's validation errors (one per union member, ``loc`` tuples mixing data keys and
member tags) into those lines, keeping at every union only the member the value came closest to.
"""

from __future__ import annotations

import difflib
import re
import reprlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pydantic

from showctl.errors import ShowFileError
from showctl.show import schema as S
from showctl.show.read import LinedDocument, Path, one_line

MAX_ERRORS = 50
"""Most error lines reported for one file (then one line saying how many more)."""

# what a union-typed field expects, in words (pydantic reports one error per union member)
_UNION_EXPECT = {
    "drones": "a drone count (integer >= 1) or a list of {id, sysid, start}",
    "amplitude_m": "one [x, y(, z)] row for all drones or one row per drone",
    "phase_deg": "a number or one number per drone",
    "rgb": "[r, g, b] for all drones or one [r, g, b] row per drone",
    "pinned": "'all' or a list of drone numbers",
}


_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")


RENAMED: dict[tuple[str, ...], str] = {
    ("safety", f"max_{q}"): (
        f"renamed: write safety.allowed_{q} (what preflight allows; limits.max_{q} is what "
        "the controller may command)")
    for q in ("horizontal_speed_m_s", "vertical_speed_m_s", "accel_m_s2")
}
"""Keys of earlier show-file versions, by (block, key): the message that names the new key."""


def fmt_path(path: Path) -> str:
    """``formations[1].offsets``; keys that are not plain names as ``['a key']``."""
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        elif _NAME.match(str(p)):
            out += ("." if out else "") + str(p)
        else:
            out += f"[{short(str(p))}]"
    return out or "(top level)"


_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxlist = 6
_REPR.maxdict = 4
_REPR.maxstring = 40
_REPR.maxother = 40
_REPR.maxlong = 40


def short(v: Any) -> str:
    """A short repr of a (possibly huge) value, for messages."""
    s = _REPR.repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def drones_text(idx: np.ndarray) -> str:
    """``drone 3`` or ``drones 2, 3`` (1-based) from 0-based indices, at most 10 named."""
    shown = ", ".join(str(int(i) + 1) for i in idx[:10])
    more = f" and {len(idx) - 10} more" if len(idx) > 10 else ""
    return ("drone " if len(idx) == 1 else "drones ") + shown + more


class ErrorLog:
    """Collects ``(line, message, path)`` triples for one file (``doc`` None: no lines)."""

    def __init__(self, fname: str, doc: LinedDocument | None) -> None:
        self.fname = fname
        self.doc = doc
        self.items: list[tuple[int, str, Path]] = []

    def add(self, path: Path, message: str, *, key: bool = False) -> None:
        """Record ``message`` at ``path``: on the line of its key when the path ends in a key
        (``initial:`` rather than the first row of a block list below it), else of its item."""
        line = 0
        if self.doc is not None:
            on_key = key or (bool(path) and isinstance(path[-1], str))
            line = self.doc.key_line(path) if on_key else self.doc.line_of(path)
        self.items.append((line, f"{fmt_path(path)}: {message}", tuple(path)))

    def raise_if_any(self) -> None:
        """Raise one ``ShowFileError`` with every recorded problem (sorted by line), if any."""
        if not self.items:
            return
        seen: set[tuple[int, str]] = set()
        lines: list[str] = []
        for line, msg, _path in sorted(self.items, key=lambda x: x[0]):
            if (line, msg) in seen:
                continue
            seen.add((line, msg))
            where = f"{self.fname}:{line}" if line else self.fname
            lines.append(f"{where}: {one_line(msg)}")
        if len(lines) > MAX_ERRORS:
            extra = len(lines) - MAX_ERRORS
            lines = lines[:MAX_ERRORS] + [f"{self.fname}: ... and {extra} more errors"]
        raise ShowFileError(lines)


# --------------------------------------------------------------------------- pydantic


_Tags = tuple[tuple[int, str], ...]


@dataclass
class PydanticError:
    """One pydantic error: its data path, the union tags it passed through, the raw error."""

    path: Path
    tags: _Tags
    err: dict[str, Any]


def walk_loc(data: Any, loc: tuple[Any, ...], etype: str) -> tuple[Path, _Tags]:
    """Split pydantic's ``loc`` into the real data path and its union-member tags.

    A tag is returned as ``(depth, tag)``: the union sits at ``path[:depth]``.
    """
    out: list[str | int] = []
    tags: list[tuple[int, str]] = []
    cur = data
    for i, el in enumerate(loc):
        last = i == len(loc) - 1
        if isinstance(cur, dict):
            if el in cur:
                out.append(el)
                cur = cur[el]
            elif last and etype in ("missing", "extra_forbidden", "invalid_key"):
                out.append(el)
            else:
                tags.append((len(out), str(el)))
        elif isinstance(cur, list):
            if isinstance(el, int) and 0 <= el < len(cur):
                out.append(el)
                cur = cur[el]
            elif not isinstance(el, int):
                tags.append((len(out), str(el)))
        else:  # a scalar has no children: what is left of loc are union tags
            tags.append((len(out), str(el)))
    return tuple(out), tuple(tags)


# errors that say only "this value is not of this member's type"
_TYPE_ERRORS = {
    "int_type",
    "int_parsing",
    "int_from_float",
    "float_type",
    "float_parsing",
    "bool_type",
    "bool_parsing",
    "string_type",
    "list_type",
    "dict_type",
    "model_type",
    "model_attributes_type",
    "literal_error",
}


def prune_unions(items: list[PydanticError]) -> list[PydanticError]:
    """Keep, at every union, only the errors of the member the value came closest to matching.

    pydantic reports every member's errors (``drones: [...]`` fails both as an integer and as a
    list). The member whose errors lie deepest in the data wins (the value had its shape), then
    the one with errors beyond mere type mismatches, then the one with fewest errors. When no
    member got past the value's own type, one error with ``type == "union"`` stands for all.
    """
    out: list[PydanticError] = []
    groups: dict[Path, dict[str, list[PydanticError]]] = {}
    for it in items:
        if not it.tags:
            out.append(it)
            continue
        depth, tag = it.tags[0]
        groups.setdefault(it.path[:depth], {}).setdefault(tag, []).append(it)

    def score(members: list[PydanticError]) -> tuple[int, bool, int]:
        depth = min(len(m.path) for m in members)
        beyond_type = any(m.err["type"] not in _TYPE_ERRORS for m in members)
        return depth, beyond_type, -len(members)

    for prefix, by_tag in groups.items():
        scored = [(score(m), m) for m in by_tag.values()]
        best = max(sc for sc, _ in scored)
        winners = [m for sc, m in scored if sc == best]
        if len(winners) > 1 and best[0] == len(prefix) and not best[1]:
            first = winners[0][0]
            err = {"type": "union", "input": first.err.get("input"), "msg": first.err.get("msg")}
            out.append(PydanticError(prefix, (), err))
            continue
        out.extend(prune_unions([PydanticError(m.path, m.tags[1:], m.err) for m in winners[0]]))
    return out


# what each required key holds, for "missing required key" messages
REQUIRED_EXPECT = {
    "version": "version: 1",
    "drones": "the drone count or a list of {id, sysid, start}",
    "formations": "a list of keyframes {t, offsets or shape}",
    "duration_s": "the show's length, s (> 0), or auto",
    "t": "the time it is reached, s (>= 0), or auto",
    "id": "the drone's number (1..N, in order)",
    "kind": "the shape: circle, grid, line, sphere, text, svg, image or points",
    "axis": "the gradient's show frame axis: x, y or z",
    "low": "[r, g, b] (0..255) at the lowest coordinate",
    "high": "[r, g, b] (0..255) at the highest coordinate",
    "on_s": "how long the LEDs are lit in each blink period, s (> 0)",
    "amplitude_m": "[x, y(, z)] for all drones or one row per drone, m",
    "period_s": "the period, s (> 0)",
    "rgb": "[r, g, b] (0..255) or one row per drone",
    "lat": "the latitude, degrees (-90..90)",
    "lon": "the longitude, degrees (-180..180)",
}


def _num(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _expect(err: dict[str, Any]) -> str:
    t = err["type"]
    ctx = err.get("ctx") or {}
    inp = err.get("input")
    got = f", got {short(inp)}"
    big_int = isinstance(inp, int) and not isinstance(inp, bool)
    table: dict[str, Callable[[], str]] = {
        "float_parsing": lambda: "expected a number" + got,
        "float_type": lambda: (
            "expected a number of sensible size, got a " + f"{len(str(inp))}-digit integer"
            if big_int
            else "expected a number" + got
        ),
        "finite_number": lambda: "expected a finite number" + got,
        "int_parsing": lambda: "expected an integer" + got,
        "int_type": lambda: "expected an integer" + got,
        "int_from_float": lambda: "expected an integer" + got,
        "bool_type": lambda: "expected true or false" + got,
        "bool_parsing": lambda: "expected true or false" + got,
        "string_type": lambda: "expected a string" + got,
        "list_type": lambda: "expected a list" + got,
        "dict_type": lambda: "expected a mapping" + got,
        "model_type": lambda: "expected a mapping" + got,
        "model_attributes_type": lambda: "expected a mapping" + got,
        "greater_than": lambda: f"expected a number > {_num(ctx.get('gt'))}" + got,
        "greater_than_equal": lambda: f"expected a number >= {_num(ctx.get('ge'))}" + got,
        "less_than": lambda: f"expected a number < {_num(ctx.get('lt'))}" + got,
        "less_than_equal": lambda: f"expected a number <= {_num(ctx.get('le'))}" + got,
        "literal_error": lambda: f"expected one of {ctx.get('expected')}" + got,
        "too_short": lambda: f"expected at least {ctx.get('min_length')} item(s)" + got,
        "too_long": lambda: f"expected at most {ctx.get('max_length')} item(s)",
        "missing": lambda: "missing required key",
        "invalid_key": lambda: "expected a string key" + got,
    }
    f = table.get(t)
    return f() if f else f"expected a valid value ({err.get('msg', 'invalid')}){got}"


def report_pydantic(exc: pydantic.ValidationError, data: Any, errs: ErrorLog) -> None:
    raw: list[PydanticError] = []
    for e in exc.errors():
        path, tags = walk_loc(data, tuple(e["loc"]), e["type"])
        raw.append(PydanticError(path, tags, dict(e)))
    by_path: dict[Path, list[dict[str, Any]]] = {}
    for it in prune_unions(raw):
        by_path.setdefault(it.path, []).append(it.err)
    for path, items in by_path.items():
        types = {e["type"] for e in items}
        if "extra_forbidden" in types:
            key = path[-1] if path else "?"
            new = RENAMED.get(tuple(str(p) for p in path[-2:]))
            if new is not None:
                errs.add(path, new, key=True)
                continue
            allowed = _allowed_keys(path[:-1])
            hint = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
            extra = f" (did you mean '{hint[0]}'?)" if hint else ""
            if allowed and not hint:
                extra = f" (expected one of: {', '.join(allowed)})"
            errs.add(path, f"unknown key {short(str(key))}{extra}", key=True)
            continue
        if "missing" in types:
            key = str(path[-1]) if path else "?"
            want = REQUIRED_EXPECT.get(key)
            tail = f": expected {want}" if want else ""
            errs.add(path[:-1] if path else path, f"missing required key '{key}'{tail}")
            continue
        name = next((p for p in reversed(path) if isinstance(p, str)), "")
        if path == ("version",):
            got = short(items[0].get("input"))
            errs.add(path, f"expected 1 (the only show-file version), got {got}")
        elif items[0]["type"] == "union":
            want = _UNION_EXPECT.get(name)
            if want is None:
                errs.add(path, f"expected a valid value, got {short(items[0].get('input'))}")
            else:
                errs.add(path, f"expected {want}, got {short(items[0].get('input'))}")
        else:
            errs.add(path, _expect(items[0]))


_MODELS_BY_KEY: dict[str, type[pydantic.BaseModel]] = {
    "graph": S.GraphModel,
    "controller": S.ControllerModel,
    "avoidance": S.AvoidanceModel,
    "anchoring": S.AnchoringModel,
    "limits": S.LimitsModel,
    "formations": S.KeyframeModel,
    "shape": S.ShapeModel,
    "motions": S.SinusoidModel,
    "lights": S.LightKeyModel,
    "origin": S.OriginModel,
    "safety": S.SafetyModel,
    "geofence": S.GeofenceModel,
    "drones": S.DroneEntry,
}


def _allowed_keys(parent: Path) -> list[str]:
    names = [p for p in parent if isinstance(p, str)]
    model: type[pydantic.BaseModel] = S.ShowFile
    if names:
        model = _MODELS_BY_KEY.get(names[-1], S.ShowFile)
    return list(model.model_fields)
