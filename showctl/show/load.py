"""Loading and validating show files: YAML with line numbers -> pydantic -> cross checks -> Show.

Every problem becomes one line ``FILE:LINE: field.path: expected ..., got ...``; all problems of a
file are reported together (up to ``MAX_ERRORS``), sorted by line, in one ``ShowFileError``.
"""

from __future__ import annotations

import copy
import difflib
import os
import re
import reprlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pydantic
import yaml

from showctl.errors import ShowFileError
from showctl.frames import GeoOrigin
from showctl.show import schema as S
from showctl.show.model import (
    AnchoringSpec,
    AvoidanceSpec,
    ControllerSpec,
    DroneSpec,
    GeofenceSpec,
    GraphSpec,
    Keyframe,
    LimitsSpec,
    SafetySpec,
    Show,
)
from showctl.show.reference import Lights, Reference, Sinusoid
from showctl.show.shapes import shape_offsets
from showctl.show.topology import (
    build_edges,
    is_strongly_connected,
    unreached_from,
    unreaching_to,
)
from showctl.show.yamlnodes import LinedDocument, Path, YAMLTooLarge, load_with_lines

MAX_ERRORS = 50
MAX_BYTES = 64 * 1024 * 1024
MAX_COORD_M = 1.0e6
"""Largest |coordinate| accepted in the show frame, m (1000 km: beyond it a show is a typo)."""
MIN_INTERVAL_S = 1e-3
"""Shortest keyframe move, sinusoid period or ramp, s: the reference divides by these (a move of
1e-300 s would make hdot and hddot overflow to inf and nan)."""
MAX_COMPLETE_DRONES = 2000
"""Largest swarm for ``graph: {kind: complete}`` (N^2 edges); larger swarms should use knn."""

# what a union-typed field expects, in words (pydantic reports one error per union member)
_UNION_EXPECT = {
    "drones": "a drone count (integer >= 1) or a list of {id, sysid, start}",
    "amplitude_m": "one [x, y(, z)] row for all drones or one row per drone",
    "phase_deg": "a number or one number per drone",
    "rgb": "[r, g, b] for all drones or one [r, g, b] row per drone",
    "pinned": "'all' or a list of drone numbers",
}


_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")


def _fmt_path(path: Path) -> str:
    """``formations[1].offsets``; keys that are not plain names as ``['a key']``."""
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        elif _NAME.match(str(p)):
            out += ("." if out else "") + str(p)
        else:
            out += f"[{_short(str(p))}]"
    return out or "(top level)"


def _one_line(text: str) -> str:
    """Messages are one line each, whatever a key or a value held."""
    return text.replace("\r", "\\r").replace("\n", "\\n")


_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxlist = 6
_REPR.maxdict = 4
_REPR.maxstring = 40
_REPR.maxother = 40
_REPR.maxlong = 40


def _short(v: Any) -> str:
    """A short repr of a (possibly huge) value, for messages."""
    s = _REPR.repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _drones_text(idx: np.ndarray) -> str:
    """``drone 3`` or ``drones 2, 3`` (1-based) from 0-based indices, at most 10 named."""
    shown = ", ".join(str(int(i) + 1) for i in idx[:10])
    more = f" and {len(idx) - 10} more" if len(idx) > 10 else ""
    return ("drone " if len(idx) == 1 else "drones ") + shown + more


class _Errors:
    """Collects ``(line, message)`` pairs for one file."""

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
        self.items.append((line, f"{_fmt_path(path)}: {message}", tuple(path)))

    def raise_if_any(self) -> None:
        if not self.items:
            return
        seen: set[tuple[int, str]] = set()
        lines: list[str] = []
        for line, msg, _path in sorted(self.items, key=lambda x: x[0]):
            if (line, msg) in seen:
                continue
            seen.add((line, msg))
            where = f"{self.fname}:{line}" if line else self.fname
            lines.append(f"{where}: {_one_line(msg)}")
        if len(lines) > MAX_ERRORS:
            extra = len(lines) - MAX_ERRORS
            lines = lines[:MAX_ERRORS] + [f"{self.fname}: ... and {extra} more errors"]
        raise ShowFileError(lines)


# --------------------------------------------------------------------------- reading


def read_show_text(path: str | os.PathLike[str]) -> str:
    """Read a show file as text, with one-line errors for missing, directory and binary files."""
    fname = os.fspath(path)
    if not os.path.exists(fname):
        raise ShowFileError([f"{fname}: no such file: expected a show file (YAML)"])
    if os.path.isdir(fname):
        raise ShowFileError([f"{fname}: is a directory: expected a show file (YAML)"])
    try:
        with open(fname, "rb") as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ShowFileError([f"{fname}: cannot read: {exc.strerror}"]) from None
    if len(data) > MAX_BYTES:
        raise ShowFileError([f"{fname}: larger than {MAX_BYTES // 2**20} MiB: not a show file"])
    if b"\x00" in data:
        raise ShowFileError([f"{fname}: binary file: expected a UTF-8 text YAML show file"])
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ShowFileError(
            [
                f"{fname}:{line}: byte {exc.start} ({data[exc.start]:#04x}) is not UTF-8: "
                "expected a UTF-8 text YAML show file"
            ]
        ) from None


def load_show(path: str | os.PathLike[str]) -> Show:
    """Load and validate a show file.

    Raises
    ------
    ShowFileError
        With one line per problem, ``FILE:LINE: field.path: message``, sorted by line.
    """
    fname = os.fspath(path)
    text = read_show_text(fname)
    try:
        doc = load_with_lines(text)
    except yaml.MarkedYAMLError as exc:
        raise ShowFileError([_one_line(_yaml_message(fname, exc))]) from None
    except YAMLTooLarge as exc:
        raise ShowFileError([f"{fname}:{exc.line}: YAML: {exc.message}"]) from None
    except yaml.reader.ReaderError as exc:
        line = text.count("\n", 0, max(exc.position, 0)) + 1
        ch = exc.character if isinstance(exc.character, int) else ord(exc.character)
        raise ShowFileError(
            [f"{fname}:{line}: character #x{ch:04x} is not allowed in YAML: expected plain text"]
        ) from None
    except yaml.YAMLError as exc:
        raise ShowFileError([f"{fname}: YAML error: {str(exc).splitlines()[0]}"]) from None
    except RecursionError:
        raise ShowFileError(
            [f"{fname}: YAML nested too deeply: expected a show (a few levels of nesting)"]
        ) from None
    if doc.data is None and () not in doc.lines:
        raise ShowFileError([f"{fname}:1: file is empty: expected a YAML mapping (a show)"])
    return _validate(doc.data, fname, doc)


def _yaml_message(fname: str, exc: yaml.MarkedYAMLError) -> str:
    """One line for a PyYAML error: line of the problem, the problem and its context."""
    problem = (exc.problem or "").strip()
    context = (exc.context or "").strip()
    mark = exc.problem_mark or exc.context_mark
    if exc.context_mark is not None and ("end of stream" in problem or "<stream end>" in problem):
        mark = exc.context_mark  # the file ended inside a quote or bracket: show where it opened
    line = mark.line + 1 if mark is not None else 1
    text = problem or context or "invalid YAML"
    if problem and context:
        cm = exc.context_mark
        if cm is not None and mark is not None and cm.line != mark.line:
            context += f" started on line {cm.line + 1}"
        text = f"{problem} ({context})"
    if isinstance(exc, yaml.constructor.ConstructorError):
        if "constructor for the tag" in problem:
            text += ": expected plain YAML (no application tags)"
        return f"{fname}:{line}: YAML error: {text}"
    hint = next((h for k, h in _YAML_HINTS if k in f"{problem} {context}"), None)
    if hint is not None and "expected" not in problem.replace("unexpected", ""):
        text += f": {hint}"
    return f"{fname}:{line}: YAML syntax error: {text}"


# what a PyYAML syntax problem usually means, when its own words do not say what was expected
_YAML_HINTS = (
    ("mapping values are not allowed", "expected aligned indentation, or quotes around a ': '"),
    ("found character '\\t'", "expected spaces for indentation (YAML forbids tabs)"),
    ("found undefined alias", "expected an anchor &name before its alias *name"),
    ("found duplicate anchor", "expected each &name once"),
    ("found unexpected end of stream", "expected a closing quote or bracket"),
    ("found unknown escape character", 'expected a known escape (\\n, \\t, \\\\, \\", ...)'),
)


def load_show_dict(mapping: Any, path: str = "<dict>") -> Show:
    """Validate an in-memory show mapping (for overrides such as ``sweep --set``)."""
    return _validate(mapping, path, None)


# --------------------------------------------------------------------------- pydantic


_Tags = tuple[tuple[int, str], ...]


@dataclass
class _PErr:
    """One pydantic error: its data path, the union tags it passed through, the raw error."""

    path: Path
    tags: _Tags
    err: dict[str, Any]


def _walk_loc(data: Any, loc: tuple[Any, ...], etype: str) -> tuple[Path, _Tags]:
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


def _prune_unions(items: list[_PErr]) -> list[_PErr]:
    """Keep, at every union, only the errors of the member the value came closest to matching.

    pydantic reports every member's errors (``drones: [...]`` fails both as an integer and as a
    list). The member whose errors lie deepest in the data wins (the value had its shape), then
    the one with errors beyond mere type mismatches, then the one with fewest errors. When no
    member got past the value's own type, one error with ``type == "union"`` stands for all.
    """
    out: list[_PErr] = []
    groups: dict[Path, dict[str, list[_PErr]]] = {}
    for it in items:
        if not it.tags:
            out.append(it)
            continue
        depth, tag = it.tags[0]
        groups.setdefault(it.path[:depth], {}).setdefault(tag, []).append(it)

    def score(members: list[_PErr]) -> tuple[int, bool, int]:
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
            out.append(_PErr(prefix, (), err))
            continue
        out.extend(_prune_unions([_PErr(m.path, m.tags[1:], m.err) for m in winners[0]]))
    return out


# what each required key holds, for "missing required key" messages
_REQUIRED_EXPECT = {
    "version": "version: 1",
    "drones": "the drone count or a list of {id, sysid, start}",
    "formations": "a list of keyframes {t, offsets or shape}",
    "duration_s": "the show's length, s (> 0)",
    "t": "the time it is reached, s (>= 0)",
    "id": "the drone's number (1..N, in order)",
    "kind": "the shape: circle, grid, line or sphere",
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
    got = f", got {_short(inp)}"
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


def _pydantic_errors(exc: pydantic.ValidationError, data: Any, errs: _Errors) -> None:
    raw: list[_PErr] = []
    for e in exc.errors():
        path, tags = _walk_loc(data, tuple(e["loc"]), e["type"])
        raw.append(_PErr(path, tags, dict(e)))
    by_path: dict[Path, list[dict[str, Any]]] = {}
    for it in _prune_unions(raw):
        by_path.setdefault(it.path, []).append(it.err)
    for path, items in by_path.items():
        types = {e["type"] for e in items}
        if "extra_forbidden" in types:
            key = path[-1] if path else "?"
            allowed = _allowed_keys(path[:-1])
            hint = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
            extra = f" (did you mean '{hint[0]}'?)" if hint else ""
            if allowed and not hint:
                extra = f" (expected one of: {', '.join(allowed)})"
            errs.add(path, f"unknown key {_short(str(key))}{extra}", key=True)
            continue
        if "missing" in types:
            key = str(path[-1]) if path else "?"
            want = _REQUIRED_EXPECT.get(key)
            tail = f": expected {want}" if want else ""
            errs.add(path[:-1] if path else path, f"missing required key '{key}'{tail}")
            continue
        name = next((p for p in reversed(path) if isinstance(p, str)), "")
        if path == ("version",):
            got = _short(items[0].get("input"))
            errs.add(path, f"expected 1 (the only show-file version), got {got}")
        elif items[0]["type"] == "union":
            want = _UNION_EXPECT.get(name)
            if want is None:
                errs.add(path, f"expected a valid value, got {_short(items[0].get('input'))}")
            else:
                errs.add(path, f"expected {want}, got {_short(items[0].get('input'))}")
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


# --------------------------------------------------------------------------- cross checks


def _rows(
    value: list[list[float]], n: int | None, path: Path, errs: _Errors, what: str
) -> np.ndarray | None:
    """Rows of 2 or 3 coordinates -> (len, 3) array with z = 0 for 2D rows; None on error."""
    ok = True
    if n is not None and len(value) != n:
        errs.add(path, f"expected {n} row{'s' if n != 1 else ''} ({what}), got {len(value)}")
        ok = False
    for i, row in enumerate(value):
        if len(row) not in (2, 3):
            errs.add(path + (i,), f"expected 2 or 3 coordinates [x, y(, z)], got {len(row)}")
            ok = False
    if not ok:
        return None
    arr = np.zeros((len(value), 3))
    for i, row in enumerate(value):
        arr[i, : len(row)] = row
    far = np.flatnonzero(np.any(np.abs(arr) > MAX_COORD_M, axis=1))
    if len(far):
        i = int(far[0])
        errs.add(path + (i,), _too_far(arr[i]))
        return None
    return arr


def _too_far(p: np.ndarray) -> str:
    big = float(np.max(np.abs(p)))
    return f"expected coordinates within {MAX_COORD_M:g} m of the show origin, got {big:g}"


def _point(value: list[float], path: Path, errs: _Errors) -> np.ndarray | None:
    if len(value) not in (2, 3):
        errs.add(path, f"expected 2 or 3 coordinates [x, y(, z)], got {len(value)}")
        return None
    p = np.zeros(3)
    p[: len(value)] = value
    if np.any(np.abs(p) > MAX_COORD_M):
        errs.add(path, _too_far(p))
        return None
    return p


def _increasing(
    times: list[float],
    base: Path,
    errs: _Errors,
    duration: float,
    what: str,
    min_gap_s: float = 0.0,
) -> bool:
    ok = True
    for i, t in enumerate(times):
        if i and t <= times[i - 1]:
            errs.add(
                base + (i, "t"),
                f"expected {what} times strictly increasing, got {t:g} after {times[i - 1]:g}",
            )
            ok = False
        elif i and t - times[i - 1] < min_gap_s * (1 - 1e-9):  # 1.001 - 1 is 0.000999...
            errs.add(
                base + (i, "t"),
                f"expected {what} times at least {min_gap_s:g} s apart, "
                f"got {t:g} after {times[i - 1]:g}",
            )
            ok = False
        if t > duration:
            errs.add(base + (i, "t"), f"expected a time <= duration_s ({duration:g}), got {t:g}")
            ok = False
    return ok


def _validate(data: Any, fname: str, doc: LinedDocument | None) -> Show:
    errs = _Errors(fname, doc)
    if doc is not None:
        for path, _line, first in doc.duplicates:
            errs.add(
                path,
                f"duplicate key '{path[-1]}' (first at line {first}): expected each key once",
                key=True,
            )
    if not isinstance(data, dict):
        kinds = {list: "a list", str: "a string", int: "an integer", float: "a number"}
        kind = "null" if data is None else kinds.get(type(data), type(data).__name__)
        line = doc.line_of(()) if doc is not None else 1
        raise ShowFileError(
            [f"{fname}:{line}: expected a mapping (a show) at the top level, got {kind}"]
        )
    try:
        m = S.ShowFile.model_validate(data)
    except pydantic.ValidationError as exc:
        _pydantic_errors(exc, data, errs)
        _cross_check_repaired(data, fname, errs)
        errs.raise_if_any()
        raise  # pragma: no cover - an error always yields a message
    show = _build(m, data, fname, errs)
    errs.raise_if_any()
    assert show is not None
    return show


# cross checks at a path that also read these other parts of the show
_DEPENDS: dict[Path, tuple[Path, ...]] = {
    ("graph",): (("controller", "anchoring"), ("formations",), ("drones",)),
    ("safety", "geofence"): (("origin",),),
    ("initial",): (("drones",),),
    ("motions",): (("duration_s",),),
    ("lights",): (("duration_s",),),
}


def _overlap(a: Path, b: Path) -> bool:
    """Whether one path lies inside the other (or they are equal)."""
    k = min(len(a), len(b))
    return a[:k] == b[:k]


def _key_cut(path: Path) -> Path:
    """The longest prefix of ``path`` that ends in a mapping key (what can be deleted)."""
    for i in range(len(path), 0, -1):
        if isinstance(path[i - 1], str):
            return path[:i]
    return ()


def _delete(data: Any, path: Path) -> None:
    cur = data
    for el in path[:-1]:
        cur = cur[el]
    if isinstance(cur, dict):
        cur.pop(path[-1], None)


def _cross_check_repaired(data: dict[str, Any], fname: str, errs: _Errors) -> None:
    """Also report the cross-check errors of a file whose schema check failed.

    Deletes each failing key (or the nearest enclosing optional key) from a copy until the schema
    accepts it (a wrong ``version`` is set to 1 instead), runs the cross checks on that, and keeps
    only their errors whose top-level section lost nothing and that depend on nothing deleted
    (unknown keys do not count: they mean nothing). Gives up when a required top-level key would
    have to go.
    """
    work = copy.deepcopy(data)
    removed: list[Path] = []
    for _ in range(25):
        try:
            m = S.ShowFile.model_validate(work)
            break
        except pydantic.ValidationError as exc:
            cuts: set[Path] = set()
            found = []
            for e in exc.errors():
                path, tags = _walk_loc(work, tuple(e["loc"]), e["type"])
                found.append(_PErr(path, tags, dict(e)))
            unknown: set[Path] = set()
            for pe in _prune_unions(found):
                if pe.path == ("version",):
                    work["version"] = 1  # nothing else depends on it
                    continue
                path = pe.path[:-1] if pe.err["type"] == "missing" else pe.path
                cut = _key_cut(path)
                if not cut:
                    return
                cuts.add(cut)
                if pe.err["type"] == "extra_forbidden":
                    unknown.add(cut)  # an unknown key means nothing: deleting it changes nothing
            for cut in sorted(cuts, key=len, reverse=True):
                _delete(work, cut)
                if cut not in unknown:
                    removed.append(cut)
    else:
        return
    cross = _Errors(fname, errs.doc)
    try:
        _build(m, work, fname, cross)
    except Exception:  # pragma: no cover - the repaired copy is only a best effort
        return
    for line, msg, path in cross.items:
        # an error depends on its own section (graph.edges on graph.kind) and on _DEPENDS
        deps = [path[:1]] + [
            d for key, ds in _DEPENDS.items() if path[: len(key)] == key for d in ds
        ]
        if not any(_overlap(r, d) for r in removed for d in deps):
            errs.items.append((line, msg, path))


def _build(m: S.ShowFile, data: dict[str, Any], fname: str, errs: _Errors) -> Show | None:
    # ---- drones
    drones: list[DroneSpec] = []
    if isinstance(m.drones, int):
        n = m.drones
        drones = [DroneSpec(id=i + 1) for i in range(n)]
    else:
        n = len(m.drones)
        if n == 0:
            errs.add(("drones",), "expected at least one drone, got an empty list")
            return None
        seen: dict[tuple[int, int], int] = {}
        for i, d in enumerate(m.drones):
            p: Path = ("drones", i)
            if d.id != i + 1:
                errs.add(
                    p + ("id",),
                    f"expected id {i + 1} (drones are numbered 1..N in order), got {d.id}",
                )
            start = _point(d.start, p + ("start",), errs) if d.start is not None else None
            if d.sysid is not None:
                key = (d.network, d.sysid)
                if key in seen:
                    errs.add(
                        p + ("sysid",),
                        f"expected a unique sysid per network, {d.sysid} is also drone {seen[key]}",
                    )
                seen[key] = i + 1
            drones.append(DroneSpec(id=i + 1, sysid=d.sysid, network=d.network, start_enu_m=start))
    # ---- keyframes
    times = [k.t for k in m.formations]
    _increasing(times, ("formations",), errs, m.duration_s, "keyframe", MIN_INTERVAL_S)
    offsets: list[np.ndarray] = []
    for i, k in enumerate(m.formations):
        p = ("formations", i)
        if (k.offsets is None) == (k.shape is None):
            errs.add(p, "expected exactly one of 'offsets' or 'shape'")
            continue
        if k.offsets is not None:
            arr = _rows(k.offsets, n, p + ("offsets",), errs, "one per drone")
        else:
            assert k.shape is not None
            arr = _shape(k.shape, n, p + ("shape",), errs)
        if arr is not None:
            offsets.append(arr)
        gap = times[i + 1] - k.t if i + 1 < len(times) else 0.0
        if gap >= MIN_INTERVAL_S * (1 - 1e-9) and k.hold_s > gap - MIN_INTERVAL_S * (1 - 1e-9):
            errs.add(
                p + ("hold_s",),
                f"expected hold_s < {gap:g} (time to the next keyframe) by at least "
                f"{MIN_INTERVAL_S:g} s, got {k.hold_s:g}",
            )
    # ---- initial positions
    starts = [d.start_enu_m for d in drones]
    # whether a start was written (a malformed one is already an error of its own)
    given = [d.start is not None for d in m.drones] if isinstance(m.drones, list) else []
    initial: np.ndarray | None = None
    if m.initial is not None:
        if any(given):
            errs.add(
                ("initial",), "expected start positions in 'initial' or in drones[].start, not both"
            )
        initial = _rows(m.initial, n, ("initial",), errs, "one per drone")
    elif given and all(given):
        if all(s is not None for s in starts):
            initial = np.stack([s for s in starts if s is not None])
    elif any(given):
        missing = np.flatnonzero(~np.asarray(given))
        errs.add(
            ("drones",),
            f"expected a start for every drone or for none, missing for {_drones_text(missing)}",
        )
    # ---- motions
    motions: list[Sinusoid] = []
    for i, mo in enumerate(m.motions):
        p = ("motions", i)
        amp = _amplitude(mo.amplitude_m, n, p + ("amplitude_m",), errs)
        if isinstance(mo.phase_deg, list):
            if len(mo.phase_deg) != n:
                errs.add(
                    p + ("phase_deg",),
                    f"expected {n} phases (one per drone), got {len(mo.phase_deg)}",
                )
                continue
            phase = np.deg2rad(np.asarray(mo.phase_deg, dtype=float))
        else:
            phase = np.full(n, np.deg2rad(mo.phase_deg))
        t_end = mo.t_end_s if mo.t_end_s is not None else m.duration_s
        if mo.t_end_s is None and t_end <= mo.t_start_s:
            errs.add(
                p + ("t_start_s",),
                f"expected t_start_s < duration_s ({m.duration_s:g}), got {mo.t_start_s:g}",
            )
            continue
        if t_end <= mo.t_start_s:
            errs.add(
                p + ("t_end_s",), f"expected t_end_s > t_start_s ({mo.t_start_s:g}), got {t_end:g}"
            )
            continue
        if mo.period_s < MIN_INTERVAL_S:
            errs.add(
                p + ("period_s",),
                f"expected period_s >= {MIN_INTERVAL_S:g}, got {mo.period_s:g}",
            )
            continue
        if 0 < mo.ramp_s < MIN_INTERVAL_S:
            errs.add(
                p + ("ramp_s",),
                f"expected ramp_s 0 (abrupt) or >= {MIN_INTERVAL_S:g}, got {mo.ramp_s:g}",
            )
            continue
        if 2 * mo.ramp_s > t_end - mo.t_start_s:
            errs.add(
                p + ("ramp_s",),
                f"expected ramp_s <= {(t_end - mo.t_start_s) / 2:g} (half the active time), "
                f"got {mo.ramp_s:g}",
            )
            continue
        if amp is not None:
            motions.append(Sinusoid(amp, mo.period_s, phase, mo.t_start_s, t_end, mo.ramp_s))
    # ---- lights
    lights = _lights(m, n, errs)
    # ---- graph
    g = m.graph
    explicit = None
    if g.kind == "explicit":
        if g.edges is None or (not g.edges and n > 1):
            errs.add(
                ("graph",), "expected 'edges: [[i, j], ...]' for kind explicit (i receives from j)"
            )
        else:
            explicit = _edges(g.edges, n, errs)
    elif g.edges is not None:
        errs.add(
            ("graph", "edges"),
            f"expected no edges for graph kind {g.kind} (edges are for kind explicit)",
        )
    if g.kind == "complete" and n > MAX_COMPLETE_DRONES:
        errs.add(
            ("graph", "kind"),
            f"expected at most {MAX_COMPLETE_DRONES} drones for a complete graph (N^2 edges), "
            f"got {n}: use kind knn",
        )
    ctrl = _controller(m, n, errs)
    geofence = _geofence(m, errs)
    if errs.items or not offsets or len(offsets) != len(m.formations):
        return None
    if initial is None:
        initial = offsets[0].copy()
        initial[:, 2] = 0.0
    if g.kind == "explicit" and explicit is None:
        return None
    edges0 = build_edges(g.kind, n, k=g.k, points_m=offsets[0], explicit=explicit)
    assert ctrl is not None
    _connectivity(edges0, n, ctrl.anchoring, errs)
    kt = np.asarray(times, dtype=float)
    ref = Reference(
        keyframe_times_s=kt,
        hold_s=np.asarray([k.hold_s for k in m.formations], dtype=float),
        offsets_enu_m=np.stack(offsets),
        motions=tuple(motions),
    )
    lim = m.limits
    limits = LimitsSpec(
        max_speed_m_s=lim.max_speed_m_s,
        max_accel_m_s2=lim.max_accel_m_s2,
        max_horizontal_speed_m_s=lim.max_horizontal_speed_m_s or lim.max_speed_m_s,
        max_vertical_speed_m_s=lim.max_vertical_speed_m_s or lim.max_speed_m_s,
        max_horizontal_accel_m_s2=lim.max_horizontal_accel_m_s2 or lim.max_accel_m_s2,
        max_vertical_accel_m_s2=lim.max_vertical_accel_m_s2 or lim.max_accel_m_s2,
    )
    s = m.safety
    safety = SafetySpec(
        min_distance_m=s.min_distance_m,
        max_altitude_m=s.max_altitude_m,
        max_horizontal_speed_m_s=s.max_horizontal_speed_m_s,
        max_vertical_speed_m_s=s.max_vertical_speed_m_s,
        max_accel_m_s2=s.max_accel_m_s2,
        min_nav_altitude_m=s.min_nav_altitude_m,
        geofence=geofence,
        geofence_action=s.geofence_action,
        battery_flight_time_s=s.battery_flight_time_s,
        min_battery_pct=s.min_battery_pct,
        slot_tolerance_m=s.slot_tolerance_m,
        formation_tolerance_m=s.formation_tolerance_m,
        vehicle_radius_m=s.vehicle_radius_m,
        landing=s.landing,
    )
    origin = None
    if m.origin is not None:
        origin = GeoOrigin(m.origin.lat, m.origin.lon, m.origin.alt_m, m.origin.heading_deg)
    if errs.items:
        return None
    return Show(
        path=fname,
        name=m.name,
        n=n,
        drones=tuple(drones),
        initial_enu_m=initial,
        duration_s=m.duration_s,
        altitude_m=m.altitude_m,
        graph=GraphSpec(
            kind=g.kind,
            k=min(g.k, max(n - 1, 1)),
            edges=tuple((int(a), int(b)) for a, b in (g.edges or [])),
        ),
        edges0=edges0,
        controller=ctrl,
        limits=limits,
        safety=safety,
        origin=origin,
        keyframes=tuple(
            Keyframe(t_s=k.t, offsets_enu_m=o, hold_s=k.hold_s)
            for k, o in zip(m.formations, offsets, strict=True)
        ),
        reference=ref,
        lights=lights,
        raw=data,
    )


def _shape(sh: S.ShapeModel, n: int, p: Path, errs: _Errors) -> np.ndarray | None:
    center = _point(sh.center, p + ("center",), errs)
    need = {"circle": "radius_m", "sphere": "radius_m", "grid": "spacing_m", "line": "spacing_m"}[
        sh.kind
    ]
    if getattr(sh, need) is None:
        errs.add(p, f"expected '{need}' for shape {sh.kind}")
        return None
    if center is None:
        return None
    with np.errstate(over="ignore", invalid="ignore"):
        arr = shape_offsets(
            sh.kind,
            n,
            center_m=center,
            radius_m=sh.radius_m,
            spacing_m=sh.spacing_m,
            columns=sh.columns,
            phase_deg=sh.phase_deg,
            plane=sh.plane,
        )
    if not np.all(np.abs(arr) <= MAX_COORD_M):  # also catches inf/nan from overflow
        size = sh.radius_m if need == "radius_m" else sh.spacing_m
        errs.add(
            p + (need,),
            f"expected a shape within {MAX_COORD_M:g} m of the show origin, "
            f"{need} {size:g} puts drones beyond it",
        )
        return None
    return arr


def _amplitude(value: Any, n: int, p: Path, errs: _Errors) -> np.ndarray | None:
    if value and isinstance(value[0], list):
        return _rows(value, n, p, errs, "one per drone")
    pt = _point(value, p, errs)
    return None if pt is None else np.tile(pt, (n, 1))


def _edges(edges: list[list[int]], n: int, errs: _Errors) -> np.ndarray | None:
    out: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    ok = True
    for i, e in enumerate(edges):
        p: Path = ("graph", "edges", i)
        if len(e) != 2:
            errs.add(p, f"expected an edge [i, j] (i receives from j), got {len(e)} numbers")
            ok = False
            continue
        a, b = e
        for v in (a, b):
            if not 1 <= v <= n:
                errs.add(p, f"expected drone numbers 1..{n}, got {v}")
                ok = False
        if a == b:
            errs.add(p, f"expected two different drones, got a self-loop [{a}, {b}]")
            ok = False
        if (a, b) in seen:
            errs.add(p, f"expected each edge once, got [{a}, {b}] again")
            ok = False
        seen.add((a, b))
        out.append((a - 1, b - 1))
    return np.asarray(out, dtype=np.int64).reshape(-1, 2) if ok else None


def _controller(m: S.ShowFile, n: int, errs: _Errors) -> ControllerSpec | None:
    c = m.controller
    p: Path = ("controller",)
    gains = c.gains
    if gains is None:
        gains = "auto" if (c.k1 is None and c.k2 is None) else "manual"
    if gains == "manual" and (c.k1 is None or c.k2 is None):
        missing = "k1" if c.k1 is None else "k2"
        errs.add(p, f"expected both k1 and k2 (or gains: auto), '{missing}' is missing")
    if gains == "auto" and (c.k1 is not None or c.k2 is not None):
        errs.add(p + ("gains",), "expected no k1/k2 with gains: auto (or gains: manual)")
    a = c.avoidance
    if a.rho_min >= a.d:
        errs.add(p + ("avoidance", "d"), f"expected d > rho_min ({a.rho_min:g}), got {a.d:g}")
    an = c.anchoring
    pinned: Any = "all"
    if an.pinned != "all":
        bad = [v for v in an.pinned if not 1 <= v <= n]
        if bad:
            errs.add(p + ("anchoring", "pinned"), f"expected drone numbers 1..{n}, got {bad[0]}")
        elif not an.pinned:
            errs.add(p + ("anchoring", "pinned"), "expected at least one pinned drone (or 'all')")
        pinned = tuple(sorted(set(an.pinned)))
    return ControllerSpec(
        gains=gains,
        k1=c.k1,
        k2=c.k2,
        k3=c.k3,
        avoidance=AvoidanceSpec(a.enabled, a.b, a.rho_min, a.d, a.delta),
        anchoring=AnchoringSpec(an.enabled, an.k_p, pinned),
    )


def _connectivity(edges0: np.ndarray, n: int, an: AnchoringSpec, errs: _Errors) -> None:
    if an.enabled:
        pins = np.flatnonzero(an.pin_mask(n))
        lost = unreached_from(edges0, n, pins)
        if len(lost):
            verb = "receives" if len(lost) == 1 else "receive"
            errs.add(
                ("graph",),
                f"expected every drone to reach a pinned drone: {_drones_text(lost)} "
                f"{verb} nothing from any pinned drone",
            )
        return
    if is_strongly_connected(edges0, n):
        return
    lost = unreached_from(edges0, n, np.array([0]))
    if len(lost):
        errs.add(
            ("graph",),
            f"expected a strongly connected graph: {_drones_text(lost)} "
            "cannot be reached from drone 1",
        )
    else:
        lost = unreaching_to(edges0, n, 0)
        errs.add(
            ("graph",),
            f"expected a strongly connected graph: drone 1 cannot be reached "
            f"from {_drones_text(lost)}",
        )


def _lights(m: S.ShowFile, n: int, errs: _Errors) -> Lights | None:
    if not m.lights:
        return None
    times = [lk.t for lk in m.lights]
    ok = _increasing(times, ("lights",), errs, m.duration_s, "light")
    ordered = ok
    keys = []
    for i, lk in enumerate(m.lights):
        p: Path = ("lights", i, "rgb")
        rows: list[Any] = list(lk.rgb) if lk.rgb and isinstance(lk.rgb[0], list) else [lk.rgb]
        if len(rows) != 1 and len(rows) != n:
            errs.add(p, f"expected [r, g, b] or {n} rows (one per drone), got {len(rows)} rows")
            ok = False
            continue
        per_drone = bool(lk.rgb) and isinstance(lk.rgb[0], list)
        for j, r in enumerate(rows):
            if len(r) != 3 or any(not 0 <= int(v) <= 255 for v in r):
                where = p + (j,) if per_drone else p
                errs.add(where, f"expected [r, g, b] with each 0..255, got {_short(r)}")
                ok = False
                break
        else:
            keys.append(np.broadcast_to(np.asarray(rows, dtype=float), (n, 3)))
        prev = times[i - 1] if i else 0.0
        if ordered and lk.fade_s > lk.t - prev + 1e-12:
            errs.add(
                ("lights", i, "fade_s"),
                f"expected fade_s <= {lk.t - prev:g} (time since the previous colour), "
                f"got {lk.fade_s:g}",
            )
            ok = False
    if not ok:
        return None
    return Lights(np.asarray(times), np.asarray([lk.fade_s for lk in m.lights]), np.stack(keys))


def _geofence(m: S.ShowFile, errs: _Errors) -> GeofenceSpec | None:
    gf = m.safety.geofence
    if gf is None:
        return None
    p: Path = ("safety", "geofence")
    if (gf.polygon is None) == (gf.polygon_latlon is None) and gf.ceiling_m is None:
        errs.add(p, "expected a polygon, a polygon_latlon or a ceiling_m")
        return None
    if gf.polygon is not None and gf.polygon_latlon is not None:
        errs.add(p, "expected one of polygon or polygon_latlon, not both")
        return None
    poly = None
    src = "polygon" if gf.polygon is not None else "polygon_latlon"
    pts = gf.polygon if gf.polygon is not None else gf.polygon_latlon
    if pts is not None:
        if len(pts) < 3:
            errs.add(p + (src,), f"expected at least 3 vertices, got {len(pts)}")
            return None
        bad = [i for i, r in enumerate(pts) if len(r) != 2]
        if bad:
            errs.add(p + (src, bad[0]), f"expected 2 numbers per vertex, got {len(pts[bad[0]])}")
            return None
        if src == "polygon":
            far = [i for i, r in enumerate(pts) if max(abs(v) for v in r) > MAX_COORD_M]
            if far:
                errs.add(p + (src, far[0]), _too_far(np.asarray(pts[far[0]], dtype=float)))
                return None
        arr = np.asarray(pts, dtype=float)
        if src == "polygon_latlon":
            off = np.flatnonzero((np.abs(arr[:, 0]) > 90) | (np.abs(arr[:, 1]) > 180))
            if len(off):
                i = int(off[0])
                errs.add(
                    p + (src, i),
                    f"expected [lat, lon] degrees within +-90, +-180, got {_short(pts[i])}",
                )
                return None
            if m.origin is None:
                errs.add(p + (src,), "expected an 'origin' in the show to place a lat/lon geofence")
                return None
            o = GeoOrigin(m.origin.lat, m.origin.lon, m.origin.alt_m, m.origin.heading_deg)
            arr = o.geodetic_to_show(arr[:, 0], arr[:, 1], np.full(len(arr), m.origin.alt_m))[:, :2]
        poly = arr
    return GeofenceSpec(polygon_enu_m=poly, ceiling_m=gf.ceiling_m, margin_m=gf.margin_m)


def iter_errors(path: str) -> Iterator[str]:
    """Yield the error lines of a show file (none if it is valid)."""
    try:
        load_show(path)
    except ShowFileError as exc:
        yield from exc.messages
