"""YAML loading that keeps line numbers.

``load_with_lines(text)`` returns the plain Python document (dicts, lists, scalars) and a map from
each node's path (a tuple of keys and indices) to its 1-based line. Duplicate keys are errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import yaml
import yaml.constructor

Path = tuple[str | int, ...]


class _Constructor(yaml.constructor.SafeConstructor):
    pass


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
        ``(path, line)`` of every key that appears twice in one mapping.
    """

    data: Any
    lines: dict[Path, int] = field(default_factory=dict)
    duplicates: list[tuple[Path, int]] = field(default_factory=list)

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
    """Parse one YAML document, keeping line numbers. Raises ``yaml.YAMLError``."""
    node = yaml.compose(text, Loader=yaml.SafeLoader)
    doc = LinedDocument(data=None)
    if node is None:
        return doc
    constructor = _Constructor()
    doc.data = _build(node, (), doc, constructor)
    return doc


def _build(node: yaml.Node, path: Path, doc: LinedDocument, c: _Constructor) -> Any:
    doc.lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        c.flatten_mapping(node)
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = c.construct_object(key_node, deep=True)
            if not isinstance(key, (str, int, float, bool)) or key is None:
                key = str(key)
            sub = path + (key,)
            if key in out:
                doc.duplicates.append((sub, key_node.start_mark.line + 1))
            doc.lines[sub + ("<key>",)] = key_node.start_mark.line + 1
            out[key] = _build(value_node, sub, doc, c)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_build(v, path + (i,), doc, c) for i, v in enumerate(node.value)]
    return c.construct_object(node, deep=True)
