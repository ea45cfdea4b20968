"""YAML read as ``yaml.safe_load`` reads it, but a key given twice in one mapping is an error.

PyYAML keeps the last of two equal keys without a word, so a sweep file with ``job:`` twice, or a
hyperparameter entry with ``policy:`` twice, runs something other than what its first key says.
:func:`load_unique` refuses it with the key and both lines named (``key 'job' given twice, lines
2 and 11``). The merge key ``<<`` (the zoo's ``<<: *default``) is YAML's own override and allowed.
"""

from __future__ import annotations

from typing import Any

import yaml

__all__ = ["DuplicateKeyError", "load_unique"]


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping of a YAML document gives a key twice."""


class _UniqueKeyLoader(yaml.SafeLoader):
    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                hash(key)
            except TypeError:
                continue  # SafeLoader refuses an unhashable key itself, with its own message
            line = key_node.start_mark.line + 1
            if key in seen:
                raise DuplicateKeyError(
                    None,
                    None,
                    f"key {key!r} given twice, lines {seen[key]} and {line} (YAML keeps only "
                    "the last; give each key once)",
                )
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


def load_unique(text: str) -> Any:
    """``text`` read as ``yaml.safe_load`` reads it; a :class:`DuplicateKeyError` (a
    ``yaml.YAMLError``) naming the key and its lines when a mapping gives a key twice."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
