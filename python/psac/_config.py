"""Configs as the engine takes them: a TOML file path, a dict of the TOML's keys, or None."""

import json
import os
from collections.abc import Mapping

from . import _native


def _plain(x):
    """NumPy scalars and arrays in a config dict, as JSON values."""
    if hasattr(x, "tolist"):
        return x.tolist()
    raise TypeError(f"config: {type(x).__name__} is not a TOML value")


def config_args(config):
    """``(path, json)`` for the native side: one of them, or neither for the defaults."""
    if config is None:
        return None, None
    if isinstance(config, (str, os.PathLike)):
        return os.fspath(config), None
    if isinstance(config, Mapping):
        return None, json.dumps(config, default=_plain)
    raise TypeError(
        f"config: {type(config).__name__}; allowed: a TOML path (str or os.PathLike), a dict "
        "of the TOML's sections, or None (the paper's defaults)"
    )


def overrides_list(overrides):
    """The ``section.key=value`` overrides as a list of strings."""
    if isinstance(overrides, str):
        return [overrides]
    return [str(o) for o in overrides]


def resolve_config(config=None, overrides=()):
    """The resolved, validated config as TOML text (what a run of the CLI saves)."""
    path, js = config_args(config)
    return _native.resolve_config(path, js, overrides_list(overrides))
