"""Parse RL-Zoo-style ``policy_kwargs`` strings without ``eval``: literals and named torch classes only."""

from __future__ import annotations

import ast
from typing import Any

import torch as th
from torch import nn

ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "GELU", "SiLU", "Mish", "Sigmoid", "Identity", "Softplus")
OPTIMIZERS = ("Adam", "AdamW", "RMSprop", "SGD")
NAMED: dict[str, Any] = {
    **{name: getattr(nn, name) for name in ACTIVATIONS},
    **{name: getattr(th.optim, name) for name in OPTIMIZERS},
}
PREFIXES = ("nn", "th.nn", "torch.nn", "th.optim", "torch.optim", "optim")


def _dotted(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


def _convert(node: ast.AST, text: str, name: str) -> Any:
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)) and isinstance(node.operand, ast.Constant):
        value = node.operand.value
        return -value if isinstance(node.op, ast.USub) else +value
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_convert(item, text, name) for item in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Dict):
        return {_convert(k, text, name): _convert(v, text, name) for k, v in zip(node.keys, node.values)}
    if isinstance(node, ast.Call) and _dotted(node.func) == "dict" and not node.args:
        return {kw.arg: _convert(kw.value, text, name) for kw in node.keywords}
    dotted = _dotted(node)
    if dotted is not None:
        prefix, _, last = dotted.rpartition(".")
        if last in NAMED and (prefix == "" or prefix in PREFIXES):
            return NAMED[last]
    segment = ast.get_source_segment(text, node) or type(node).__name__
    raise ValueError(
        f"{name}: {segment!r} is not allowed. Use literals (numbers, strings, lists, dicts, dict(...)) and "
        f"named classes: activations {', '.join(ACTIVATIONS)} and optimizers {', '.join(OPTIMIZERS)} (e.g. nn.ReLU)."
    )


def parse_kwargs(value: str | dict[str, Any], name: str = "policy_kwargs") -> dict[str, Any]:
    """``"dict(net_arch=[256, 256], activation_fn=nn.ReLU)"`` -> ``{"net_arch": [256, 256], "activation_fn": nn.ReLU}``."""
    if isinstance(value, dict):
        return {k: parse_kwargs(v, k) if isinstance(v, str) and k.endswith("_kwargs") else v for k, v in value.items()}
    try:
        tree = ast.parse(value.strip(), mode="eval")
    except SyntaxError as e:
        raise ValueError(f"{name}: cannot parse {value!r}: {e.msg}") from e
    result = _convert(tree.body, value, name)
    if not isinstance(result, dict):
        raise ValueError(f"{name} must be a dict, got {value!r}")
    return result
