"""YAML loading that keeps line numbers.

``load_with_lines(text)`` returns the plain Python document (dicts, lists, scalars) and a map from
each node's path (a tuple of keys and indices) to its 1-based line. Duplicate keys are errors.

Beyond PyYAML's safe loader: floats written with an exponent but no dot (``1e3``, YAML 1.2 style)
are floats, not strings; mapping keys are always strings (a key written ``1`` or ``true`` keeps its
source text, so it is reported as an unknown key, not as a type error); recursive aliases and alias
expansions far larger than the text ("billion laughs") are refused with :class:`YAMLTooLarge`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import yaml
import yaml.constructor

Path = tuple[str | int, ...]


class _Constructor(yaml.constructor.SafeConstructor):
    pass


class _Loader(yaml.SafeLoader):
    """The safe loader, plus YAML 1.2 floats with an exponent and no dot (``1e3``, ``-2E-4``)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


class YAMLTooLarge(yaml.YAMLError):
    """A document whose aliases recurse or expand to far more nodes than its text holds."""

    def __init__(self, message: str, line: int) -> None:
        super().__init__(message)
        self.message = message
        self.line = line


@dataclass
class LinedDocument:
    """A YAML document with the line of every node.

    Attributes
    ----------
    data
        The document as plain Python objects.
    lines
        ``path -> line`` (1-based) of every value node; for mapping keys, ``path + ("<key>",)``
        holds the key's own line.
    duplicates
        ``(path, line, first_line)`` of every repeated key of a mapping: the repeat's line and the
        line where the key first appeared.
    """

    data: Any
    lines: dict[Path, int] = field(default_factory=dict)
    duplicates: list[tuple[Path, int, int]] = field(default_factory=list)

    def line_of(self, path: Path) -> int:
        """Line of ``path``, or of its nearest existing ancestor (1 if none)."""
        p = tuple(path)
        while p:
            if p in self.lines:
                return self.lines[p]
            p = p[:-1]
        return self.lines.get((), 1)

    def key_line(self, path: Path) -> int:
        """Line of the mapping key that ends ``path`` (falls back to the value's line)."""
        return self.lines.get(tuple(path) + ("<key>",), self.line_of(path))


def load_with_lines(text: str) -> LinedDocument:
    """Parse one YAML document, keeping line numbers.

    Raises
    ------
    yaml.YAMLError
        On a syntax error (``yaml.MarkedYAMLError`` carries the line), or :class:`YAMLTooLarge`
        for recursive aliases or an alias expansion beyond ``2 * len(text) + 10**6`` nodes.
    """
    node = yaml.compose(text, Loader=_Loader)
    doc = LinedDocument(data=None)
    if node is None or (
        isinstance(node, yaml.ScalarNode) and node.value == "" and not node.tag.endswith(":str")
    ):
        return doc  # nothing, or only "---": an empty document (``lines`` stays empty)
    b = _Builder(doc, _Constructor(), budget=2 * len(text) + 1_000_000)
    doc.data = b.build(node, ())
    return doc


class _Builder:
    """Turns a composed node tree into plain objects, recording lines; guards alias abuse."""

    def __init__(self, doc: LinedDocument, c: _Constructor, budget: int) -> None:
        self.doc = doc
        self.c = c
        self.budget = budget
        self.stack: set[int] = set()

    def build(self, node: yaml.Node, path: Path) -> Any:
        line = node.start_mark.line + 1
        self.budget -= 1
        if self.budget < 0:
            raise YAMLTooLarge(
                "aliases expand to far more nodes than the file holds: "
                "expected a show without alias bombs",
                line,
            )
        self.doc.lines[path] = line
        if isinstance(node, yaml.ScalarNode):
            try:
                return self.c.construct_object(node, deep=True)
            except yaml.YAMLError:
                raise
            except Exception:  # any failure of a PyYAML constructor on input is the input's
                # they raise bare ValueError, IndexError, KeyError, ... for e.g. 2020-13-45,
                # !!int abc, an empty !!int
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"cannot read {_clip(node.value)!r} as {_tag_name(node.tag)}",
                    node.start_mark,
                ) from None
        plain = _MAP_TAG if isinstance(node, yaml.MappingNode) else _SEQ_TAG
        if node.tag != plain:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                f"unsupported tag {node.tag!r}: expected a plain YAML mapping or list",
                node.start_mark,
            )
        if id(node) in self.stack:
            raise YAMLTooLarge("recursive alias: expected no alias inside its own anchor", line)
        self.stack.add(id(node))
        try:
            if isinstance(node, yaml.MappingNode):
                return self._mapping(node, path)
            if isinstance(node, yaml.SequenceNode):
                return [self.build(v, path + (i,)) for i, v in enumerate(node.value)]
            return self.c.construct_object(node, deep=True)  # pragma: no cover
        finally:
            self.stack.discard(id(node))

    def _mapping(self, node: yaml.MappingNode, path: Path) -> dict[str, Any]:
        # keys written in this mapping (not brought in by a ``<<`` merge): only these can be
        # duplicates; a written key overriding a merged one is what merge keys are for
        own = {id(k) for k, _ in node.value if k.tag != _MERGE_TAG}
        self.c.flatten_mapping(node)
        out: dict[str, Any] = {}
        written: set[str] = set()
        for key_node, value_node in node.value:
            key_line = key_node.start_mark.line + 1
            if isinstance(key_node, yaml.ScalarNode):
                # keys are names: keep what was written (``1``, ``true``, ``~``) as the name
                key = str(key_node.value)
            else:
                key = _flow_text(key_node)
            sub = path + (key,)
            is_own = id(key_node) in own
            if key in written and not is_own:
                continue  # a merged value never overrides a written one
            if key in written:
                first = self.doc.lines.get(sub + ("<key>",), key_line)
                self.doc.duplicates.append((sub, key_line, first))
            if is_own:
                written.add(key)
            # the later occurrence wins (as in PyYAML); its lines are the ones recorded
            self.doc.lines[sub + ("<key>",)] = key_line
            out[key] = self.build(value_node, sub)
        return out


_MAP_TAG = "tag:yaml.org,2002:map"
_MERGE_TAG = "tag:yaml.org,2002:merge"
_SEQ_TAG = "tag:yaml.org,2002:seq"


def _clip(text: str, n: int = 40) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def _tag_name(tag: str) -> str:
    """``tag:yaml.org,2002:timestamp`` -> ``a timestamp``; other tags as written."""
    prefix = "tag:yaml.org,2002:"
    if not tag.startswith(prefix):
        return repr(tag)
    name = tag[len(prefix) :]
    return ("an " if name[:1] in tuple("aeiou") else "a ") + name


def _flow_text(node: yaml.Node) -> str:
    """A short flow-style rendering of a complex (sequence or mapping) key, for messages."""
    if isinstance(node, yaml.ScalarNode):
        return str(node.value)
    if isinstance(node, yaml.SequenceNode):
        return "[" + ", ".join(_flow_text(v) for v in node.value[:5]) + "]"
    if isinstance(node, yaml.MappingNode):
        return "{" + ", ".join(f"{_flow_text(k)}: ..." for k, _ in node.value[:5]) + "}"
    return "?"  # pragma: no cover
