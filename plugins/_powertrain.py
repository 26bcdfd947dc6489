"""The electric powertrain of the energy platoon: torque limit, efficiency map, electric power.

Two tables from the paper's case study ship with the plugins as package data (``data/*.csv``):

* ``torque_limit.csv``: the motor's maximum torque ``T_max(omega_m)`` [Nm] against motor speed
  ``omega_m`` [rad/s], 180 Nm up to 285 rad/s, falling to 84.46 Nm at 1140 rad/s;
* ``efficiency_map.csv``: the efficiency ``eta(omega_m, |T_m|)`` of battery and motor together,
  13 speeds (0..1140 rad/s) x 17 torques (0..180 Nm), peak 0.89, symmetric in the torque's sign.

Units are rad/s throughout. The paper's figure labels the speed axis rpm, but with gear ratio
``r_g = 10`` and wheel radius ``R_e = 0.3`` m the motor speed is ``omega_m = r_g v / R_e``, and
only rad/s puts the 1140 limit at a car speed (34.2 m/s) that fits the case study's 15-37 m/s;
read as rpm it would cap the car at 3.6 m/s.

Both lookups are piecewise-linear interpolation (bilinear for the map), clamped to the table's
range, in torch (differentiable in both arguments, batched, any dtype and device) and in NumPy
(the certification's float64 arithmetic; the two agree to round-off). The map is looked up at
``|T_m|``: the public code fed the signed torque to a neural surrogate that extrapolated to
``eta = 0.43`` at -80 Nm, and its torque-limit lookup always returned the last row (a constant
~84 Nm cap); neither is repeated here.

Electric power (paper, Sec. 4.2): ``P = T_m omega_m eta(omega_m, |T_m|)^(-sign T_m)``: motoring
draws ``T_m omega_m / eta`` from the battery, regeneration returns ``|T_m| omega_m eta``.

Example:
    >>> import torch
    >>> pt = Powertrain.default()
    >>> pt.torque_limit(torch.tensor([0.0, 332.5, 2000.0], dtype=torch.float64)).tolist()
    [180.0, 177.38, 84.46]
    >>> round(pt.efficiency(torch.tensor(475.0), torch.tensor(-56.25)).item(), 4)
    0.89
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from functools import cache, cached_property, lru_cache
from importlib import resources

import numpy as np
import torch

__all__ = ["Powertrain", "electric_power", "load_table"]


def _read_rows(name: str) -> list[list[str]]:
    text = resources.files(__package__).joinpath("data", name).read_text(encoding="utf-8")
    return [row for row in csv.reader(io.StringIO(text)) if row and not row[0].startswith("#")]


@cache
def load_table(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """A table of the package data: ``(row_axis [R], values [R] or [R, C], column_axis [C] or None)``.

    The first non-comment line is the header: ``axis_name,value`` (a 1-D table) or
    ``axis_name,c_1,...,c_C`` (a 2-D table, the ``c_j`` are the column axis). The axes must
    increase strictly.

    Raises:
        ValueError: a malformed table (naming the file and the problem).

    Example:
        >>> omega, t_max, _ = load_table("torque_limit.csv")
        >>> omega[[0, -1]].tolist(), t_max[[0, -1]].tolist()
        ([0.0, 1140.0], [180.0, 84.46])
    """
    rows = _read_rows(name)
    header, body = rows[0], rows[1:]
    try:
        data = np.array([[float(x) for x in row] for row in body], dtype=np.float64)
    except ValueError as exc:
        raise ValueError(f"{name}: non-numeric entry ({exc})") from None
    if data.ndim != 2 or data.shape[1] != len(header):
        raise ValueError(f"{name}: every row needs {len(header)} numbers")
    axis = data[:, 0]
    columns = None
    values = data[:, 1] if len(header) == 2 else data[:, 1:]
    if len(header) > 2:
        columns = np.array([float(x) for x in header[1:]], dtype=np.float64)
        if np.any(np.diff(columns) <= 0):
            raise ValueError(f"{name}: the column axis must increase strictly")
    if np.any(np.diff(axis) <= 0):
        raise ValueError(f"{name}: the row axis must increase strictly")
    return axis, values, columns


@dataclass(frozen=True)
class _Axis:
    """A table axis as tensors of one dtype and device; ``step`` is set when it is uniform."""

    grid: torch.Tensor
    first: float
    last: float
    step: float | None

    @classmethod
    def of(cls, values: tuple[float, ...], like: dict) -> _Axis:
        diffs = np.diff(values)
        uniform = bool(np.allclose(diffs, diffs[0], rtol=1e-12, atol=0))
        return cls(torch.tensor(values, **like), values[0], values[-1], float(diffs[0]) if uniform else None)

    def locate(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Cell index ``i`` and fraction ``w`` in ``[0, 1]`` of ``x`` (clamped to the axis' range)."""
        x = x.clamp(self.first, self.last)
        n = self.grid.numel()
        if self.step is not None:  # uniform axis: no search (most of the step's cost otherwise)
            i = torch.floor((x.detach() - self.first) / self.step).long().clamp(0, n - 2)
        else:
            i = (torch.bucketize(x.detach(), self.grid, right=True) - 1).clamp(0, n - 2)
        lo = self.grid[i]
        return i, (x - lo) / (self.grid[i + 1] - lo)


def electric_power(torque: torch.Tensor, omega: torch.Tensor, eta: torch.Tensor) -> torch.Tensor:
    """``P = T omega eta^(-sign T)`` [W]: drawn from the battery (> 0) or returned to it (< 0).

    Example:
        >>> t = torch.tensor([100.0, -100.0, 0.0])
        >>> electric_power(t, torch.full((3,), 500.0), torch.full((3,), 0.8)).tolist()
        [62500.0, -40000.0, 0.0]
    """
    mech = torque * omega
    return torch.where(torque >= 0, mech / eta, mech * eta)


@dataclass(frozen=True)
class Powertrain:
    """Motor torque limit and efficiency map (tables in rad/s and Nm), with lookups.

    Attributes:
        omega_limit: ``[R]`` motor speeds of the torque-limit table [rad/s].
        torque_max: ``[R]`` maximum motor torque at those speeds [Nm].
        omega_map, torque_map: the efficiency map's axes [rad/s], [Nm] (``[P]``, ``[Q]``).
        eta_map: ``[P, Q]`` efficiency (dimensionless, in (0, 1]).
    """

    omega_limit: tuple[float, ...]
    torque_max: tuple[float, ...]
    omega_map: tuple[float, ...]
    torque_map: tuple[float, ...]
    eta_map: tuple[tuple[float, ...], ...]

    @classmethod
    def default(cls) -> Powertrain:
        """The paper's tables (``data/torque_limit.csv``, ``data/efficiency_map.csv``)."""
        return _default()

    @property
    def omega_max(self) -> float:
        """The motor's top speed [rad/s]: the last row of the torque-limit table."""
        return self.omega_limit[-1]

    # --- torch (differentiable) ----------------------------------------------------------

    @cached_property
    def _tensors(self) -> dict:
        return {}

    def _tables(self, like: torch.Tensor) -> tuple[_Axis, torch.Tensor, _Axis, _Axis, torch.Tensor]:
        """The tables as tensors of ``like``'s dtype and device, built once per (dtype, device)."""
        key = (like.dtype, like.device)
        if key not in self._tensors:
            kw = dict(dtype=like.dtype, device=like.device)
            self._tensors[key] = (
                _Axis.of(self.omega_limit, kw), torch.tensor(self.torque_max, **kw),
                _Axis.of(self.omega_map, kw), _Axis.of(self.torque_map, kw),
                torch.tensor(self.eta_map, **kw).reshape(-1),
            )
        return self._tensors[key]

    def torque_limit(self, omega: torch.Tensor) -> torch.Tensor:
        """``T_max(omega)`` [Nm], linear between table rows, constant beyond the ends; ``omega``'s shape."""
        axis, table, _, _, _ = self._tables(omega)
        i, w = axis.locate(omega)
        lo = table[i]
        return lo + w * (table[i + 1] - lo)

    def efficiency(self, omega: torch.Tensor, torque: torch.Tensor) -> torch.Tensor:
        """``eta(omega, |torque|)``, bilinear, clamped to the map; broadcast shape of the inputs."""
        omega, torque = torch.broadcast_tensors(omega, torque)
        _, _, rows, cols, flat = self._tables(omega)
        i, u = rows.locate(omega)
        j, w = cols.locate(torque.abs())
        width = cols.grid.numel()
        k = i * width + j
        a, b = flat[k], flat[k + 1]
        c, d = flat[k + width], flat[k + width + 1]
        top = a + w * (b - a)
        bottom = c + w * (d - c)
        return top + u * (bottom - top)

    def power(self, omega: torch.Tensor, torque: torch.Tensor) -> torch.Tensor:
        """Electric power [W] at motor speed ``omega`` [rad/s] and torque [Nm] (see :func:`electric_power`)."""
        return electric_power(torque, omega, self.efficiency(omega, torque))

    # --- NumPy (certification) -----------------------------------------------------------

    def torque_limit_np(self, omega: np.ndarray) -> np.ndarray:
        """:meth:`torque_limit` in NumPy float64."""
        return np.interp(np.asarray(omega, dtype=np.float64), self.omega_limit, self.torque_max)

    def max_limit_slope(self) -> float:
        """``max |dT_max / domega|`` over the table [Nm / (rad/s)] (bounds the step's monotonicity)."""
        return float(np.max(np.abs(np.diff(self.torque_max) / np.diff(self.omega_limit))))


@lru_cache(maxsize=1)
def _default() -> Powertrain:
    omega_l, t_max, _ = load_table("torque_limit.csv")
    omega_m, eta, torques = load_table("efficiency_map.csv")
    if torques is None or eta.ndim != 2:
        raise ValueError("efficiency_map.csv: expected a 2-D table")
    if np.any(eta <= 0) or np.any(eta > 1):
        raise ValueError("efficiency_map.csv: efficiencies must lie in (0, 1]")
    return Powertrain(tuple(omega_l), tuple(t_max), tuple(omega_m), tuple(torques),
                      tuple(tuple(r) for r in eta))
