"""Controller plug-ins: the paper's three and a user's own, all run by the one compiled loop.

  spec     what a controller is (config, pack, compiled step and commit, signals)
  hybrid   HAIPC, HIPC and HIPC_SW (the paper's), built from the blocks of mjexo.control

`resolve("haipc")` gives a built-in spec; `resolve("path/to/file.py:Name")` loads `Name` from a
user's file (a `ControllerSpec`). An episode holds a `Controller(spec, config)`: `Controller.of(name,
**fields)` is one at its spec's default config.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import pathlib
import sys
import typing

from mjexo.controllers.hybrid import SPECS, ControllerConfig, ControllerKind
from mjexo.controllers.spec import (ACT_SIGNATURE, COMMIT_SIGNATURE, MEAS, OPTIONAL_TERMS, OUT, REF, STEP_SIGNATURE,
                                     ActionPort, Controller, ControllerInputs, ControllerSpec, SOURCES, PackContext,
                                     Packed, compiled_act, compiled_commit, compiled_step, fields, no_action)
from mjexo.errors import ConfigError

BUILTIN = {spec.name: spec for spec in SPECS.values()}
_LOADED: dict[str, ControllerSpec] = {}

__all__ = ["ACT_SIGNATURE", "ActionPort", "BUILTIN", "COMMIT_SIGNATURE", "Controller", "ControllerConfig",
           "ControllerInputs", "ControllerKind", "ControllerSpec", "MEAS", "OPTIONAL_TERMS", "OUT", "PackContext",
           "Packed", "REF", "STEP_SIGNATURE", "compiled_act", "compiled_commit", "compiled_step", "fields",
           "no_action", "resolve"]


def resolve(name: str) -> ControllerSpec:
    """A controller by name: haipc, hipc, hipcsw, or FILE.py:NAME (relative to the working directory)."""
    text = str(name)
    if ":" in text and text.split(":")[0].endswith(".py"):
        return load_file(*text.rsplit(":", 1))
    return BUILTIN[ControllerKind.parse(text).value]


def load_file(file: str, attr: str) -> ControllerSpec:
    """Load the ControllerSpec `attr` from a Python file. Raises ConfigError naming the problem."""
    path = pathlib.Path(file).resolve()
    key = f"{path}:{attr}"
    if key in _LOADED:
        return _LOADED[key]
    if not path.is_file():
        raise ConfigError(f"controller file not found: {file}")
    module_name = "mjexo_user_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
    module = sys.modules.get(module_name)
    if module is None:
        spec = importlib.util.spec_from_file_location(module_name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[module_name] = module  # numba's cache and dataclasses need the module registered
        try:
            spec.loader.exec_module(module)
        except SystemExit as exc:  # sys.exit() at import: not the caller's exit code
            del sys.modules[module_name]
            raise ConfigError(f"{file}: cannot load: it calls sys.exit({exc.code!r}) when imported") from None
        except Exception as exc:  # a user's file: report what it raised, in one line
            del sys.modules[module_name]
            raise ConfigError(f"{file}: cannot load: {type(exc).__name__}: {exc}") from None
    obj = getattr(module, attr, None)
    if not isinstance(obj, ControllerSpec):
        found = [n for n, v in vars(module).items() if isinstance(v, ControllerSpec)]
        raise ConfigError(f"{file}: has no ControllerSpec named '{attr}'"
                          + (f" (it has: {', '.join(found)})" if found else ""))
    try:
        obj.check()
    except TypeError as exc:
        raise ConfigError(f"{file}: {exc}") from None
    if obj.name in BUILTIN:
        raise ConfigError(f"{file}: controller name '{obj.name}' is taken by a built-in controller")
    try:  # the config must be built from its defaults and its annotations resolved (every field a key)
        typing.get_type_hints(obj.config_type)
        obj.config_type()
    except Exception as exc:
        raise ConfigError(f"{file}: controller '{obj.name}': its config {obj.config_type.__name__} cannot be built "
                          f"from its defaults: {type(exc).__name__}: {exc}") from None
    SOURCES[id(obj)] = (file, str(path), attr)
    _LOADED[key] = obj
    return obj


def load_shipped(path: str, attr: str, source: str) -> ControllerSpec:
    """A user's spec sent from another process (ControllerSpec.__reduce__): loaded from `path` if
    the file there is the one sent, else from the sent source, written once under the user cache
    (a Ray worker on a machine without the file)."""
    p = pathlib.Path(path)
    try:
        same = p.is_file() and p.read_text() == source
    except OSError:
        same = False
    if not same:
        digest = hashlib.sha256(source.encode()).hexdigest()[:16]
        folder = pathlib.Path(os.environ.get("XDG_CACHE_HOME", pathlib.Path.home() / ".cache")) / "mjexo" / "shipped" / digest
        folder.mkdir(parents=True, exist_ok=True)
        p = folder / pathlib.Path(path).name
        if not p.is_file() or p.read_text() != source:
            tmp = p.with_name(p.name + f".{os.getpid()}.partial")
            tmp.write_text(source)
            tmp.replace(p)
    return load_file(str(p), attr)
