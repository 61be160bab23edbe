"""The algorithms every shared test runs, derived from their declarations (sb3_offline.registry): a new algorithm's
folder declares its small test settings (``tiny``, ``variants``) and gets these tests with no edit here."""

from __future__ import annotations

from typing import Any

from sb3_offline.registry import DECLARATIONS

NET = [32, 32]


def small(settings: dict[str, Any], net_arch=NET, batch_size: int = 32) -> dict[str, Any]:
    """A declaration's test settings over small networks and batches (its own ``policy_kwargs`` kept)."""
    policy_kwargs = {"net_arch": list(net_arch), **settings.get("policy_kwargs", {})}
    return {"batch_size": batch_size, **settings, "policy_kwargs": policy_kwargs}


def model_list(**flags: bool) -> list[tuple[type, dict[str, Any]]]:
    """(class, small constructor kwargs) for each declared algorithm with ``flags`` and each of its variants."""
    out = []
    for a in DECLARATIONS.values():
        if all(getattr(a, flag) == value for flag, value in flags.items()):
            out += [(a.load(), small(settings)) for settings in a.test_settings()]
    return out


def label(name: str, settings: dict[str, Any], variant: int) -> str:
    """``name``, or for a variant ``name-<its first key>`` (``afu-variant``, ``cql-lagrange``)."""
    return name if variant == 0 else f"{name}-{next(iter(settings))}"


def ids(models) -> list[str]:
    return [f"{cls.__name__}-{kwargs['variant']}" if "variant" in kwargs else cls.__name__ for cls, kwargs in models]


def named_settings(**flags: bool) -> dict[str, tuple[type, dict[str, Any]]]:
    """``{label: (class, settings)}`` (settings without the small networks) for each declared algorithm with
    ``flags`` and each of its variants."""
    out = {}
    for a in DECLARATIONS.values():
        if all(getattr(a, flag) == value for flag, value in flags.items()):
            for k, settings in enumerate(a.test_settings()):
                out[label(a.name, a.variants[k - 1] if k else {}, k)] = (a.load(), settings)
    return out


# (class, constructor kwargs small enough for a test): every Box-action algorithm and variant; ONLINE_LIST those that
# go on online (BC does not), for the tests of both phases.
MODEL_LIST = model_list(box=True)
IDS = ids(MODEL_LIST)
ONLINE_LIST = model_list(box=True, online=True)
ONLINE_IDS = ids(ONLINE_LIST)


def settings_of(name: str, **over: Any) -> dict[str, Any]:
    """The small constructor kwargs of the algorithm ``name`` (its ``tiny``), with ``over``."""
    return {**small(DECLARATIONS[name].tiny), **over}


def _literal(value: Any) -> str:
    if isinstance(value, dict):
        return "dict(" + ",".join(f"{k}={_literal(v)}" for k, v in value.items()) + ")"
    return repr(value).replace(" ", "")


def cli_params(name: str, net_arch=NET, batch_size: int = 32) -> list[str]:
    """The small settings of the algorithm ``name`` as ``-params key:value`` strings (RL Zoo's and the CLI's)."""
    return [f"{k}:{_literal(v)}" for k, v in small(DECLARATIONS[name].tiny, net_arch, batch_size).items()]
