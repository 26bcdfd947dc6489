"""Signal Temporal Logic: parse formulas and spec files, monitor traces with NumPy or torch.

Example:
    >>> import numpy as np
    >>> from stl import parse
    >>> phi = parse("G[0,2](d <= dmax & d >= dmin)", params={"dmax": 5, "dmin": 1})
    >>> phi.robustness({"d": np.array([2.0, 3.0, 4.0, 6.0])}, dt=1.0).tolist()
    [1.0, -1.0, -1.0, -1.0]
"""

from stl.errors import SpecError, STLError, STLSyntaxError, TraceError, UnknownNameError
from stl.online import Monitor
from stl.parser import parse
from stl.spec import Requirement, Spec, parse_spec
from stl.syntax import Formula

__all__ = [
    "Formula",
    "Monitor",
    "Requirement",
    "STLError",
    "STLSyntaxError",
    "Spec",
    "SpecError",
    "TraceError",
    "UnknownNameError",
    "parse",
    "parse_spec",
]

__version__ = "0.1.0"
