"""Hand-written STL test cases shared by every backend's tests.

``CASES``: formula text, trace and expected robustness, worked out by hand from
``docs/semantics.md`` (each comment shows the working where it is not obvious). ``BAD_INPUTS``:
inputs every backend must refuse, and the error class it must raise.

Traces use ``dt = 1`` unless a case gives ``time`` or ``dt``. Values are exact binary fractions so
that every backend must match exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

INF = math.inf
NAN = math.nan


@dataclass(frozen=True, eq=False)
class Case:
    """One formula on one trace and the robustness signal it must give."""

    id: str
    formula: str
    signals: dict[str, list[float]]
    expected: list[float]
    time: list[float] | None = None
    dt: float | None = None
    params: dict[str, float] = field(default_factory=dict)


X3 = {"x": [1.0, 2.0, 3.0]}
X4 = {"x": [3.0, 1.0, 2.0, 4.0]}

CASES: list[Case] = [
    # Predicates and arithmetic.
    Case("gt", "x > 0", X3, [1, 2, 3]),
    Case("le", "x <= 2", X3, [1, 0, -1]),
    Case("eq", "x == 2", X3, [-1, 0, -1]),
    Case("ne", "x != 2", X3, [1, 0, 1]),
    Case("arith", "x + y * 2 > 0", {"x": [1, 2], "y": [0.5, -1]}, [2, 0]),
    Case("abs", "abs(x - 3) < 1", X3, [-1, 0, 1]),
    Case("neg", "-x >= -2", X3, [1, 0, -1]),
    # IEEE division: 1/0 = inf, 0/0 = nan (documented, not an error).
    Case("div0", "x / y > 0", {"x": [1, 0, -1], "y": [0, 0, 2]}, [INF, NAN, -0.5]),
    Case("param", "x <= xmax", {"x": [1, 3]}, [1, -1], params={"xmax": 2}),
    # Boolean connectives.
    Case("not", "!(x > 1)", X3, [0, -1, -2]),
    Case("and", "x > 1 & x < 3", X3, [0, 1, 0]),
    Case("or", "x > 2 | x < 2", X3, [1, 0, 1]),
    Case("implies", "x > 2 -> x > 1", X3, [1, 1, 2]),  # max(-[-1,0,1], [0,1,2])
    Case("iff", "x > 1 <-> x < 3", X3, [0, 1, 0]),
    Case("true", "true", X3, [INF, INF, INF]),
    Case("false", "false", X3, [-INF, -INF, -INF]),
    Case("and-true", "x > 0 & true", X3, [1, 2, 3]),
    Case("or-false", "x > 0 | false", X3, [1, 2, 3]),
    Case("false-implies", "false -> x > 5", X3, [INF, INF, INF]),
    # Future operators; x - 1 = [2, 0, 1, 3].
    Case("G01", "G[0,1](x > 1)", X4, [0, 0, 1, 3]),
    Case("F12", "F[1,2](x > 1)", X4, [1, 3, 3, -INF]),  # last window is empty
    Case("G23-empty", "G[2,3](x > 0)", X3, [3, INF, INF]),
    Case("G", "G(x > 0)", {"x": [3, 1, 2]}, [1, 1, 2]),
    Case("F", "F(x > 0)", {"x": [3, 1, 2]}, [3, 2, 2]),
    Case("G-huge", "G[0,1000000](x > 0)", {"x": [3, 1, 2]}, [1, 1, 2]),
    Case("nested", "G[0,2](F[0,1](x > 0))", {"x": [1, -2, 3, -4, 0]}, [1, 0, 0, 0, 0]),
    Case("G-true", "G[0,1](true)", X3, [INF, INF, INF]),
    Case("F-true-empty", "F[5,6](true)", X3, [-INF, -INF, -INF]),
    Case("G-false-empty", "G[5,6](false)", X3, [INF, INF, INF]),
    # Past operators.
    Case("H01", "H[0,1](x > 1)", X4, [2, 0, 0, 1]),
    Case("O11", "O[1,1](x > 1)", X4, [-INF, 2, 0, 1]),
    Case("H", "H(x > 0)", {"x": [3, 1, 2]}, [3, 1, 1]),
    Case("O", "O(x > 0)", {"x": [3, 1, 2]}, [3, 3, 3]),
    # Until, inclusive: phi must hold at the witness sample too. At i = 0 the witness j = 1 has
    # psi = 5 but phi = -1, so the result is -1 (rtamt's until, which skips phi at j, gives 2).
    Case("U01", "x > 0 U[0,1] y > 0", {"x": [2, -1, 3], "y": [-1, 5, 0]}, [-1, -1, 0]),
    # i=0: j in {1,2}: min(3, min(1,-1)), min(-1, ...) -> -1; i=2: j=3: min(4, min(2,3)) = 2.
    Case("U12", "x > 0 U[1,2] y > 0", {"x": [1, -1, 2, 3], "y": [-2, 3, -1, 4]}, [-1, -1, 2, -INF]),
    # u[i] = min(x[i], max(y[i], u[i+1])): u2 = 3, u1 = min(1, max(0, 3)) = 1, u0 = 1.
    Case("U", "x > 0 U y > 0", {"x": [2, 1, 3], "y": [-1, 0, 5]}, [1, 1, 3]),
    Case("U-false", "x > 0 U[0,2] false", X3, [-INF, -INF, -INF]),
    Case("true-U", "true U[1,1] x > 0", X3, [2, 3, -INF]),  # = F[1,1](x > 0)
    # Since: i=0: j=0: min(5, 2); i=1: j in {0,1}: min(5, min(2,-1)), min(0, -1) -> -1.
    Case("S01", "x > 0 S[0,1] y > 0", {"x": [2, -1, 3], "y": [5, 0, -1]}, [2, -1, -1]),
    Case("S", "x > 0 S y > 0", {"x": [3, 1, 2], "y": [5, 0, -1]}, [3, 1, 1]),
    # Past window [t-3, t-2]: empty at t = 0, 1; at t = 2 it is {0}: min(5, min(3, 1, 2)) = 1.
    Case("S-empty", "x > 0 S[2,3] y > 0", {"x": [3, 1, 2], "y": [5, 0, -1]}, [-INF, -INF, 1]),
    # Non-uniform time: windows are in time units, not samples.
    Case(
        "F12-nonuniform", "F[1,2](x > 0)", {"x": [1, 2, 3, 4, 5]}, [3, 4, 5, 5, -INF],
        time=[0, 0.5, 2, 2.5, 4],
    ),
    Case(
        "G13-gap", "G[1,3](x > 0)", {"x": [1, 2, 3, 4]}, [2, INF, 4, INF], time=[0, 1, 5, 6]
    ),
    Case(
        "U-nonuniform", "x > 0 U[1,2] y > 0", {"x": [1, 2, -1, 4], "y": [0, 0, 3, 1]},
        # i0 (t=0): j=1 (t=1): min(0, min(1, 2)) = 0, j=2 (t=2): min(3, min(1, 2, -1)) = -1;
        # i1 (t=1): j=2: -1, j=3 (t=2.5): -1; i2 (t=2): no sample in [3, 4]; i3: none.
        [0, -1, -INF, -INF], time=[0, 1, 2, 2.5],
    ),
    # Round-off: 3 * 0.1 != 0.3 in floating point, yet the window [t+0.3, t+0.3] holds t + 3 dt.
    Case("roundoff-F", "F[0.3,0.3](x > 0)", {"x": [0, 1, 2, 3, 4]}, [3, 4, -INF, -INF, -INF], dt=0.1),
    Case("roundoff-O", "O[0.3,0.3](x > 0)", {"x": [0, 1, 2, 3, 4]}, [-INF, -INF, -INF, 0, 1], dt=0.1),
    # Issue 13: prev / next shift by one sample (not by time); +inf past either end, like an
    # empty G or H window. x - 1 = [2, 0, 1, 3].
    Case("prev", "prev(x > 1)", X4, [INF, 2, 0, 1]),
    Case("next", "next(x > 1)", X4, [0, 1, 3, INF]),
    Case("prev-strong", "!prev(!(x > 1))", X4, [-INF, 2, 0, 1]),
    Case("prev-nonuniform", "prev(x > 1)", X4, [INF, 2, 0, 1], time=[0, 0.5, 2, 2.5]),
    Case("G-next", "G[0,1](next(x > 1))", X4, [0, 1, 3, INF]),
    # prev / next of values (x = [3, 1, 2, 4]): +inf past the trace as for formulas, so
    # x - prev(x) = [-inf, -2, 1, 2] and next(x) - x = [-2, 1, 2, inf].
    Case("prev-value", "x - prev(x) <= 0.5", X4, [INF, 2.5, -0.5, -1.5]),
    Case("next-value", "next(x) - x >= 1", X4, [-3, 0, 1, INF]),
    Case("prev-value-abs", "abs(x - prev(x)) <= 1.5", X4, [-INF, -0.5, 0.5, -0.5]),
    # prev(prev(x)) = [inf, inf, 3, 1]
    Case("prev-value-twice", "prev(prev(x)) < x", X4, [-INF, -INF, -1, 3]),
    Case("prev-value-nonuniform", "x - prev(x) <= 0.5", X4, [INF, 2.5, -0.5, -1.5], time=[0, 0.5, 2, 2.5]),
    Case("prev-value-const", "prev(2) > 1", X3, [INF, 1, 1]),
    # G[0,1] of [inf, 2.5, -0.5, -1.5]
    Case("G-prev-value", "G[0,1](x - prev(x) <= 0.5)", X4, [2.5, -0.5, -1.5, -1.5]),
    # prev(x) - 2 > 0 and prev(x > 2) have the same robustness [inf, 1, -1, 0]: a <-> a is |a|.
    Case("prev-value-vs-formula", "prev(x) - 2 > 0 <-> prev(x > 2)", X4, [INF, 1, 1, 0]),
    # rise = phi & prev(!phi), fall = !phi & prev(phi); x - 2 = [1, -1, 0, 2].
    # rise: [1 (first sample: phi), min(-1, -1), min(0, 1), min(2, -0)]
    Case("rise", "rise(x > 2)", X4, [1, -1, 0, 0]),
    # fall: [-1 (first sample: !phi), min(1, 1), min(-0, -1), min(-2, 0)]
    Case("fall", "fall(x > 2)", X4, [-1, 1, -1, -2]),
    # xor = max(min(a, -b), min(-a, b)); a = x - 1 = [2, 0, 1], b = y = [1, -2, 0.5].
    Case("xor", "x > 1 xor y > 0", {"x": [3, 1, 2], "y": [1, -2, 0.5]}, [-1, 0, -0.5]),
    # Functions; log(0) = -inf and pow(0, -1) = inf are IEEE values, not errors.
    Case("sqrt", "sqrt(x) > 1", {"x": [4, 1, 0.25]}, [1, 0, -0.5]),
    Case("log", "log(x) < 0", {"x": [1, 0]}, [0, INF]),
    Case("exp", "exp(x) >= 1", {"x": [0]}, [0]),
    Case("pow", "pow(x, 2) <= 4", {"x": [1, -2, 3]}, [3, 0, -5]),
    Case("pow-inf", "pow(x, -1) > 0", {"x": [0, 2]}, [INF, 0.5]),
    # ** is pow: 4 - x**2 = [3, 0, -5]; -x ** 2 is -(x ** 2); 2 ** x ** 2 is 2 ** (x ** 2).
    Case("power", "x ** 2 <= 4", {"x": [1, -2, 3]}, [3, 0, -5]),
    Case("power-neg", "-x ** 2 >= -4", {"x": [1, -2, 3]}, [3, 0, -5]),
    Case("power-right", "2 ** x ** 2 > 1", {"x": [0, 1, 2]}, [0, 1, 15]),
    Case("power-neg-exponent", "x ** -1 > 0", {"x": [2, 4, 0]}, [0.5, 0.25, INF]),
    Case("min-max", "max(x, y) - min(x, y) <= 1", {"x": [1, 3], "y": [2, 0]}, [0, -2]),
    # One sample.
    Case("T1-G", "G[0,5](x > 0)", {"x": [2]}, [2]),
    Case("T1-F-empty", "F[1,2](x > 0)", {"x": [2]}, [-INF]),
    Case("T1-U", "x > 0 U[0,1] y > 0", {"x": [1], "y": [3]}, [1]),
]


@dataclass(frozen=True, eq=False)
class BadInput:
    """An input every backend must refuse with ``error`` (the name of an ``stl.errors`` class)."""

    id: str
    formula: str
    signals: dict[str, list]
    error: str
    kwargs: dict = field(default_factory=dict)


BAD_INPUTS: list[BadInput] = [
    BadInput("unknown-signal", "G(spd > 0)", {"speed": [1.0, 2.0]}, "UnknownNameError"),
    BadInput("length-mismatch", "x > y", {"x": [1.0, 2.0], "y": [1.0, 2.0, 3.0]}, "TraceError"),
    BadInput("time-length", "x > 0", {"x": [1.0, 2.0]}, "TraceError", {"time": [0.0, 1.0, 2.0]}),
    BadInput("time-decreasing", "x > 0", {"x": [1.0, 2.0]}, "TraceError", {"time": [1.0, 0.0]}),
    BadInput("time-repeated", "x > 0", {"x": [1.0, 2.0]}, "TraceError", {"time": [1.0, 1.0]}),
    BadInput("time-nan", "x > 0", {"x": [1.0, 2.0]}, "TraceError", {"time": [0.0, NAN]}),
    BadInput("time-inf", "x > 0", {"x": [1.0, 2.0]}, "TraceError", {"time": [0.0, INF]}),
    BadInput("time-2d", "x > 0", {"x": [1.0, 2.0]}, "TraceError", {"time": [[0.0, 1.0]]}),
    BadInput("dt-zero", "x > 0", {"x": [1.0, 2.0]}, "TraceError", {"dt": 0.0}),
    BadInput("dt-negative", "x > 0", {"x": [1.0, 2.0]}, "TraceError", {"dt": -1.0}),
    BadInput("time-and-dt", "x > 0", {"x": [1.0, 2.0]}, "TraceError", {"time": [0, 1], "dt": 1.0}),
    BadInput("batch-mismatch", "x > y", {"x": [[1.0, 2.0]] * 2, "y": [[1.0, 2.0]] * 3}, "TraceError"),
    BadInput("empty", "x > 0", {"x": []}, "TraceError"),
    BadInput("scalar", "x > 0", {"x": 1.0}, "TraceError"),
    BadInput("not-numbers", "x > 0", {"x": ["a", "b"]}, "TraceError"),
    BadInput("ragged", "x > 0", {"x": [[1.0, 2.0], [1.0]]}, "TraceError"),
    BadInput("sqrt-negative", "sqrt(x) > 0", {"x": [1.0, -1.0]}, "STLError"),
    BadInput("log-negative", "G(log(x) > 0)", {"x": [1.0, -1.0]}, "STLError"),
    BadInput("pow-negative-base", "pow(x, 1.5) > 0", {"x": [-1.0]}, "STLError"),
    BadInput("power-negative-base", "G(x ** 0.5 > 0)", {"x": [4.0, -1.0]}, "STLError"),
]
