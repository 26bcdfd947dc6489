"""Plugin discovery: the ``adversarial.plugins`` entry-point group, loaded lazily.

A package exposes a system by naming its class in ``pyproject.toml``::

    [project.entry-points."adversarial.plugins"]
    mysystem = "mypackage.mysystem:MySystem"

Only the plugin asked for is imported. A plugin whose import fails is reported (one
:class:`PluginWarning` naming the entry point and the exception) and skipped, so one broken
package never breaks the others. :func:`register` adds a class in-process (tests, notebooks);
such registrations win over entry points of the same name.

Example:
    >>> Platoon = load_plugin("platoon")  # the entry point of this package
    >>> class Slower(Platoon):
    ...     name = "slower"
    >>> register("slower", Slower)
    >>> load_plugin("slower") is Slower, "slower" in available_plugins()
    (True, True)
    >>> unregister("slower")
"""

from __future__ import annotations

import inspect
import warnings
from importlib import metadata
from typing import TYPE_CHECKING, Any

from adversarial.errors import ConfigError, PluginError
from stl._names import did_you_mean

if TYPE_CHECKING:  # pragma: no cover
    from adversarial.system import System

__all__ = ["GROUP", "PluginWarning", "available_plugins", "list_plugins", "load_plugin",
           "make_system", "register", "unregister"]

GROUP = "adversarial.plugins"

_registered: dict[str, type[System]] = {}
_loaded: dict[str, type[System]] = {}


class PluginWarning(UserWarning):
    """A plugin entry point that failed to import (it is skipped)."""


def register(name: str, cls: type[System]) -> None:
    """Make ``cls`` available as plugin ``name`` in this process (overrides an entry point).

    Raises:
        TypeError: ``cls`` is not a subclass of :class:`~adversarial.system.System`.
    """
    from adversarial.system import System

    if not (isinstance(cls, type) and issubclass(cls, System)):
        raise TypeError(f"register({name!r}, ...): expected a System subclass, got {cls!r}")
    _registered[name] = cls


def unregister(name: str) -> None:
    """Forget an in-process registration (no-op if ``name`` was not registered)."""
    _registered.pop(name, None)


def _entry_points() -> dict[str, metadata.EntryPoint]:
    # Deduplicate by name: an editable install can list the same entry point twice.
    return {ep.name: ep for ep in metadata.entry_points(group=GROUP)}


def available_plugins() -> list[str]:
    """Names of every known plugin, sorted, without importing any of them."""
    return sorted(set(_entry_points()) | set(_registered))


def _load_entry_point(ep: metadata.EntryPoint) -> type[System]:
    from adversarial.system import System

    cls = ep.load()
    if not (isinstance(cls, type) and issubclass(cls, System)):
        raise TypeError(f"{ep.value} is {cls!r}, not a System subclass")
    return cls


def _warn_broken(ep: metadata.EntryPoint, exc: BaseException) -> None:
    msg = f"plugin {ep.name!r} ({ep.value}) failed to load and is skipped: {type(exc).__name__}: {exc}"
    warnings.warn(" ".join(msg.split()), PluginWarning, stacklevel=3)


def load_plugin(name: str) -> type[System]:
    """The plugin class called ``name``.

    Raises:
        PluginError: no plugin has that name (the message lists the available ones, with a
            did-you-mean), or its entry point failed to import (the message names the exception).
    """
    if name in _registered:
        return _registered[name]
    if name in _loaded:
        return _loaded[name]
    eps = _entry_points()
    if name not in eps:
        raise PluginError(_unknown_message(name, eps))
    ep = eps[name]
    try:
        cls = _load_entry_point(ep)
    except Exception as exc:
        detail = " ".join(f"{type(exc).__name__}: {exc}".split())
        raise PluginError(f"plugin {name!r} ({ep.value}) failed to load: {detail}") from exc
    _loaded[name] = cls
    return cls


def list_plugins() -> dict[str, type[System]]:
    """Every plugin that loads, by name (sorted); broken ones are warned about and skipped."""
    found: dict[str, type[System]] = {}
    for name, ep in sorted(_entry_points().items()):
        if name in _registered:
            continue
        try:
            found[name] = _loaded.get(name) or _load_entry_point(ep)
            _loaded[name] = found[name]
        except Exception as exc:
            _warn_broken(ep, exc)
    found.update(_registered)
    return dict(sorted(found.items()))


def _unknown_message(name: str, eps: dict[str, metadata.EntryPoint]) -> str:
    # Only here are all entry points imported: the message must not offer a plugin that breaks.
    working, broken = list(_registered), []
    for other, ep in sorted(eps.items()):
        if other in _registered:
            continue
        try:
            _loaded[other] = _loaded.get(other) or _load_entry_point(ep)
            working.append(other)
        except Exception as exc:
            broken.append(f"{other} ({type(exc).__name__})")
    working = sorted(working)
    listing = ", ".join(working) if working else "none (is the package installed? pip install -e .)"
    broken_note = f"; broken, failing to import: {', '.join(broken)}" if broken else ""
    return f"unknown plugin {name!r}{did_you_mean(name, working)}; available: {listing}{broken_note}"


def _accepts(sig: inspect.Signature, name: str) -> bool:
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    params = sig.parameters.values()
    return (name in sig.parameters and sig.parameters[name].kind in kinds) or any(
        p.kind is inspect.Parameter.VAR_KEYWORD for p in params)


def make_system(cls: type[System], params: Any = None, dt: float | None = None) -> System:
    """An instance of plugin class ``cls``: ``cls(params=params, dt=dt)``.

    Args:
        cls: a :class:`~adversarial.system.System` subclass.
        params: its ``Params`` instance or a mapping of parameter name -> value (``None``: the
            defaults).
        dt: the sampling period (``None``: the plugin's ``dt``).

    Raises:
        ConfigError: a bad parameter or ``dt`` (one line naming it).
        PluginError: the class's constructor does not take ``(params=None, *, dt=None)``, or it
            failed for another reason (the message names the exception).

    Example:
        >>> platoon = make_system(load_plugin("platoon"), {"v_max": "30"}, dt=0.1)
        >>> platoon.dt, platoon.params.v_max
        (0.1, 30.0)
    """
    label = getattr(cls, "name", cls.__name__)
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):  # a C-level constructor: nothing to inspect, call it
        sig = None
    if sig is not None and not (_accepts(sig, "params") and _accepts(sig, "dt")):
        raise PluginError(f"plugin {label!r}: {cls.__name__}{sig} must accept the keyword "
                          "arguments params= and dt= (keep System.__init__'s signature)")
    try:
        return cls(params=params, dt=dt)
    except ConfigError:
        raise
    except Exception as exc:
        detail = " ".join(f"{type(exc).__name__}: {exc}".split())
        raise PluginError(f"plugin {label!r} cannot be created: {detail}") from None
