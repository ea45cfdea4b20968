"""YAML read as ``yaml.safe_load`` reads it, but a key given twice in one mapping is an error.

PyYAML keeps the last of two equal keys without a word, so a sweep file with ``job:`` twice, or a
hyperparameter entry with ``policy:`` twice, runs something other than what its first key says.
:func:`load_unique` refuses it with the key and both lines named (``key 'job' given twice, lines
2 and 11``). The merge key ``<<`` (the zoo's ``<<: *default``) is YAML's own override and allowed.
:func:`text_number_hint` says why a number was refused as text: YAML 1.1 reads ``1e9`` (and even
``1.0e9``) as a string, a float needing a dot and a signed exponent (``1.0e+9``).
"""

from __future__ import annotations

import json
import re
from typing import Any

import yaml

__all__ = ["DuplicateKeyError", "load_unique", "text_number_hint", "yaml_float"]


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


_EXPONENT = re.compile(r"([-+]?)(\d*)\.?(\d*)[eE]([-+]?)(\d+)")


def yaml_float(text: str) -> str | None:
    """How to write the number ``text`` so that YAML 1.1 reads it as a float (``'1e9'`` ->
    ``'1.0e+9'``, ``'nan'`` -> ``'.nan'``); None when ``text`` is not a number Python reads, or
    YAML reads it as a number already."""
    try:
        value = float(text)
    except ValueError:
        return None
    if "_" in text or not isinstance(yaml.safe_load(text), str):
        return None
    m = _EXPONENT.fullmatch(text.strip())
    if m is not None:
        sign, whole, frac, exp_sign, exp = m.groups()
        return f"{sign}{whole or '0'}.{frac or '0'}e{exp_sign or '+'}{exp}"
    if value != value:
        return ".nan"
    if value in (float("inf"), float("-inf")):
        return ".inf" if value > 0 else "-.inf"
    return None


def _strings(value: Any) -> list[str]:
    if isinstance(value, str):
        return [value]
    if isinstance(value, dict):
        return [s for k, v in value.items() for s in _strings(k) + _strings(v)]
    if isinstance(value, (list, tuple)):
        return [s for v in value for s in _strings(v)]
    return []


def text_number_hint(data: Any, message: str) -> str | None:
    """For a refusal ``message`` about YAML ``data``: ``"'1e9' is text to YAML; write 1.0e+9
    (...)"`` for each string of ``data`` that reads as a number and that the message names (quoted, as ``repr`` or JSON show it); None when it names none, so a string
    that is meant as text is never blamed."""
    hints = []
    for text in dict.fromkeys(_strings(data)):
        fix = yaml_float(text)
        if fix is not None and (repr(text) in message or json.dumps(text) in message):
            why = " (a YAML 1.1 float has a dot and a signed exponent)" if "e" in fix else ""
            hints.append(f"{text!r} is text to YAML; write {fix}{why}")
    return "; ".join(hints) or None
