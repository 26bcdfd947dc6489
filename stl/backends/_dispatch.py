"""The one dispatch mechanism of the backends: a table of rules, folded over the tree.

A backend (or an evaluation mode of one: exact, first-sample, online...) is a :class:`Rules`
table that maps each node class to a rule ``rule(ctx, node, *operands)``, where ``operands`` are
the already computed values of the node's children, left to right (``node.children()``). The
table's :meth:`Rules.evaluate` walks the tree children first, without recursion, so formulas of
any depth evaluate, and memoises by structure: equal subformulas are computed once.

A new operator is one ``@RULES.rule(NewNode)`` per backend; a new mode is a new table, possibly
:meth:`derived <Rules.derive>` from an existing one, overriding the rules that differ. A rule
registered with ``operands=False`` receives no operand values: it evaluates what it needs
itself (a mode that looks at only part of a subtree, as ``sliding_robustness`` does).

Example:
    >>> from stl import syntax as S
    >>> SIZE = Rules("size")
    >>> @SIZE.rule(S.Node)
    ... def _(ctx, node, *kids):
    ...     return 1 + sum(kids)
    >>> SIZE.evaluate(S.And(S.TrueF(), S.Not(S.FalseF())), ctx=None)
    4
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from stl import syntax as S
from stl.errors import STLError

__all__ = ["Rules"]

Rule = Callable[..., Any]
_MISSING = object()


class Rules:
    """Node class -> rule, for one backend and evaluation mode.

    Args:
        name: how messages name the table (``"NumPy backend"``).
        parent: a table whose rules this one starts from (see :meth:`derive`).
        fallback: ``fallback(ctx, node)`` for node classes no rule covers (an opaque rule);
            by default such a node is an error naming the table and the class.
    """

    def __init__(self, name: str, parent: Rules | None = None, fallback: Rule | None = None) -> None:
        self.name = name
        self._rules: dict[type, tuple[Rule, bool]] = dict(parent._rules) if parent else {}
        self._fallback = fallback if fallback is not None else (parent._fallback if parent else None)
        self._cache: dict[type, tuple[Rule, bool]] = {}

    def rule(self, *classes: type, operands: bool = True) -> Callable[[Rule], Rule]:
        """Decorator: register ``fn`` for ``classes`` (and their subclasses without a rule).

        Args:
            classes: node classes the rule evaluates.
            operands: pass the children's values (``True``), or nothing (the rule evaluates
                what it needs itself).
        """

        def register(fn: Rule) -> Rule:
            for cls in classes:
                self._rules[cls] = (fn, operands)
            self._cache.clear()
            return fn

        return register

    def derive(self, name: str, fallback: Rule | None = None) -> Rules:
        """A new table starting from this one's rules, for a mode that overrides some of them."""
        return Rules(name, parent=self, fallback=fallback)

    def covers(self, cls: type) -> bool:
        """True if nodes of class ``cls`` have a rule (their own or a base class's)."""
        return self._find(cls) is not None

    def _find(self, cls: type) -> tuple[Rule, bool] | None:
        found = self._cache.get(cls)
        if found is None:
            for base in cls.__mro__:
                if base in self._rules:
                    found = self._rules[base]
                    break
            else:
                if self._fallback is None:
                    return None
                found = (self._fallback, False)
            self._cache[cls] = found
        return found

    def _lookup(self, node: S.Node) -> tuple[Rule, bool]:
        found = self._cache.get(type(node)) or self._find(type(node))
        if found is None:
            raise STLError(f"the {self.name} cannot evaluate {type(node).__name__}")
        return found

    def evaluate(self, root: S.Node, ctx: Any, memo: dict[S.Node, Any] | None = None) -> Any:
        """The value of ``root``: every rule applied children first, each subtree once.

        Args:
            root: the tree.
            ctx: passed to every rule (the signals, the time base, options).
            memo: node -> value of nodes already evaluated with this table and ``ctx``; give
                the same dict to several calls to share their work.

        Raises:
            STLError: a node class has no rule in this table.
        """
        memo = {} if memo is None else memo
        done: dict[int, Any] = {}  # id(node) -> value: one structural lookup per node object
        stack: list[tuple[S.Node, bool]] = [(root, False)]
        while stack:
            node, ready = stack.pop()
            key = id(node)
            if key in done:
                continue
            if not ready:
                value = memo.get(node, _MISSING)
                if value is not _MISSING:
                    done[key] = value
                    continue
            fn, wants = self._lookup(node)
            if not wants:
                done[key] = memo[node] = fn(ctx, node)
            elif ready:
                done[key] = memo[node] = fn(ctx, node, *[done[id(k)] for k in node.children()])
            else:
                stack.append((node, True))
                stack.extend((k, False) for k in reversed(node.children()) if id(k) not in done)
        return done[id(root)]
