"""Plugin discovery: the ``adversarial.plugins`` entry-point group, loaded lazily.

A package exposes a system by naming its class in ``pyproject.toml``::

    [project.entry-points."adversarial.plugins"]
    mysystem = "mypackage.mysystem:MySystem"

Only the plugin asked for is imported. A plugin whose import fails is reported (one
:class:`PluginWarning` naming the entry point and the exception) and skipped, so one broken
package never breaks the others. :func:`register` adds a class in-process (tests, notebooks);
such registrations win over entry points of the same name.

Example:
    >>> from adversarial.system import System
    >>> class Toy(System):  # doctest: +SKIP
    ...     ...
    >>> register("toy", Toy)  # doctest: +SKIP
    >>> load_plugin("toy") is Toy  # doctest: +SKIP
    True
"""

from __future__ import annotations

import difflib
import warnings
from importlib import metadata
from typing import TYPE_CHECKING

from adversarial.errors import PluginError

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
        known = available_plugins()
        close = difflib.get_close_matches(name, known, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        listing = ", ".join(known) if known else "none (is the package installed? pip install -e .)"
        raise PluginError(f"unknown plugin {name!r}{hint} (available: {listing})")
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


def make_system(cls: type[System], dt: float | None = None) -> System:
    """An instance of plugin class ``cls`` with sampling period ``dt`` (default: the class's).

    Raises:
        PluginError: the class cannot be instantiated without arguments.
    """
    try:
        system = cls() if dt is None else cls(dt=dt)
    except TypeError:
        try:
            system = cls()
        except TypeError as exc:
            raise PluginError(f"plugin {cls.__name__} cannot be created: {exc}") from None
        if dt is not None:
            system.dt = dt
    return system
