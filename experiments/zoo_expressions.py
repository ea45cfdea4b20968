"""The Python expressions rl-baselines3-zoo writes inside hyperparameter files, read as data.

The zoo stores ``policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.ReLU)"`` and evaluates the
string; a hyperparameter file (or a ``--set`` value) that is evaluated runs whatever code it holds.
:func:`parse_expression` reads the same strings with :mod:`ast` and builds the value itself, allowing
only: numbers, strings, ``True``/``False``/``None``, lists, tuples, dict displays with literal keys,
``dict(key=value, ...)`` calls, unary minus, and the names of :data:`ALLOWED_NAMES` (activation
functions, optimizers and the zoo's ``RMSpropTFLike``). Anything else (a call of another function, an
attribute of something else, ``__import__``, a lambda, a comprehension, an operator) is refused with
the key and the offending fragment named.
"""

from __future__ import annotations

import ast
import importlib
from collections.abc import Callable
from typing import Any

__all__ = ["ALLOWED_NAMES", "ExpressionError", "parse_expression"]

_ACTIVATIONS = (
    "ReLU",
    "Tanh",
    "ELU",
    "LeakyReLU",
    "GELU",
    "SiLU",
    "Sigmoid",
    "Softplus",
    "Mish",
    "SELU",
    "CELU",
    "Hardtanh",
    "Identity",
)
_OPTIMIZERS = ("Adam", "AdamW", "SGD", "RMSprop", "Adagrad", "Adamax", "RAdam", "NAdam")
_RMSPROP_TF = "stable_baselines3.common.sb2_compat.rmsprop_tf_like.RMSpropTFLike"

#: Every name an expression may use, spelled as the zoo's files spell it, and the object it means
#: (``module.attribute``, imported only when the expression uses it).
ALLOWED_NAMES: dict[str, str] = {
    **{
        f"{prefix}.{a}": f"torch.nn.{a}"
        for a in _ACTIVATIONS
        for prefix in ("nn", "th.nn", "torch.nn")
    },
    **{
        f"{prefix}.{o}": f"torch.optim.{o}"
        for o in _OPTIMIZERS
        for prefix in ("th.optim", "torch.optim", "optim")
    },
    "RMSpropTFLike": _RMSPROP_TF,
    "th.optim.RMSpropTFLike": _RMSPROP_TF,
}


class ExpressionError(ValueError):
    """A hyperparameter expression that is not plain data."""


def _dotted(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


def _resolve(name: str) -> Any:
    module, _, attr = ALLOWED_NAMES[name].rpartition(".")
    return getattr(importlib.import_module(module), attr)


def parse_expression(text: str, key: str, *, resolve: Callable[[str], Any] = _resolve) -> Any:
    """The value of the zoo expression ``text`` given for ``key``, built without ``eval``.

    ``resolve`` turns an allowed name (a key of :data:`ALLOWED_NAMES`) into its object; the
    default imports it. Raises :class:`ExpressionError` naming ``key`` for anything that is not
    data."""
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, MemoryError, RecursionError) as err:
        why = err.msg if isinstance(err, SyntaxError) and err.msg else type(err).__name__
        raise ExpressionError(f"{key}={text!r} is not a valid expression ({why})") from None

    def refuse(node: ast.AST, what: str) -> ExpressionError:
        fragment = ast.get_source_segment(text.strip(), node) or type(node).__name__
        return ExpressionError(
            f"{key}={text!r}: {what} {fragment!r} is not allowed; a hyperparameter expression may "
            "hold numbers, strings, True/False/None, lists, tuples, dicts, dict(key=value, ...), "
            f"and the names {', '.join(sorted({n.split('.')[0] for n in ALLOWED_NAMES}))}.* "
            "listed in softrigid.experiments.zoo_expressions.ALLOWED_NAMES"
        )

    def build(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant) and isinstance(
            node.value, (int, float, complex, str, bool, type(None))
        ):
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            value = build(node.operand)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise refuse(node, "the operator on")
            return -value if isinstance(node.op, ast.USub) else value
        if isinstance(node, ast.List):
            return [build(e) for e in node.elts]
        if isinstance(node, ast.Tuple):
            return tuple(build(e) for e in node.elts)
        if isinstance(node, ast.Dict):
            out: dict[Any, Any] = {}
            for k, v in zip(node.keys, node.values):
                if k is None:
                    raise refuse(v, "the unpacking")
                kv = build(k)
                if not isinstance(kv, (str, int, float, bool, type(None))):
                    raise refuse(k, "the key")
                out[kv] = build(v)
            return out
        if isinstance(node, ast.Call):
            if not (isinstance(node.func, ast.Name) and node.func.id == "dict"):
                raise refuse(node, "the call")
            if node.args or any(kw.arg is None for kw in node.keywords):
                raise refuse(node, "dict() with positional or ** arguments")
            return {kw.arg: build(kw.value) for kw in node.keywords}
        if isinstance(node, (ast.Name, ast.Attribute)):
            name = _dotted(node)
            if name in ALLOWED_NAMES:
                return resolve(name)
            raise refuse(node, "the name")
        raise refuse(node, "the expression")

    return build(tree.body)
