"""Regenerate the example traces: ``python examples/make_examples.py``.

A two-car platoon sampled every 0.05 s for 10 s (201 samples), columns ``time`` [s], ``d`` (gap
``x_leader - x_follower``) [m], ``v_l`` and ``v_f`` (speeds) [m/s]. The leader follows a seeded,
smooth random acceleration profile; the follower runs a proportional-derivative controller on
the gap. Both accelerations are clamped to [-5, 5] m/s^2, with rolling friction 0.01 g, and
speeds to [0, 37] m/s (the paper's platoon, see /work/shared/reference.md).

* ``platoon_trace.csv``: a well-tuned follower; the gap stays within [2, 10] m.
* ``platoon_violation.csv``: the leader brakes hard (-4 m/s^2 for 1.5 s) at t = 4 s and the
  follower, with soft gains, reacts 0.6 s late; the gap falls to about 1 m.

Check them with ``stl check examples/platoon.stl examples/platoon_trace.csv``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

DT = 0.05
STEPS = 200  # 10 s
A_MAX = 5.0
V_MAX = 37.0
FRICTION = 0.01 * 9.81
HERE = Path(__file__).resolve().parent


def leader_accel(rng: np.random.Generator, brake_at: float | None) -> np.ndarray:
    """A smooth random acceleration profile [m/s^2], optionally with a 1.5 s hard brake (-4 m/s^2)."""
    t = np.arange(STEPS) * DT
    freqs = rng.uniform(0.1, 0.5, size=3)
    phases = rng.uniform(0, 2 * np.pi, size=3)
    amps = rng.uniform(0.3, 1.0, size=3)
    a = (amps[:, None] * np.sin(2 * np.pi * freqs[:, None] * t + phases[:, None])).sum(0)
    if brake_at is not None:
        a[(t >= brake_at) & (t < brake_at + 1.5)] = -0.8 * A_MAX
    return a


def simulate(seed: int, *, brake_at: float | None, kp: float, kd: float, delay: float) -> np.ndarray:
    """Columns time, d, v_l, v_f of shape [STEPS + 1, 4]."""
    rng = np.random.default_rng(seed)
    a_lead = leader_accel(rng, brake_at)
    lag = int(round(delay / DT))
    x_l, x_f, v_l, v_f = 6.0, 0.0, 18.0, 17.5
    d_ref = 6.0
    rows = []
    history: list[tuple[float, float]] = []  # what the follower observes, delayed
    for i in range(STEPS + 1):
        d = x_l - x_f
        rows.append((i * DT, d, v_l, v_f))
        history.append((d, v_l - v_f))
        if i == STEPS:
            break
        seen_d, seen_dv = history[max(0, i - lag)]
        a_f = np.clip(kp * (seen_d - d_ref) + kd * seen_dv, -A_MAX, A_MAX)
        a_l = np.clip(a_lead[i], -A_MAX, A_MAX)
        # Semi-implicit Euler, friction opposing motion, speeds kept in [0, V_MAX].
        v_l = float(np.clip(v_l + (a_l - FRICTION) * DT, 0.0, V_MAX))
        v_f = float(np.clip(v_f + (a_f - FRICTION) * DT, 0.0, V_MAX))
        x_l += v_l * DT
        x_f += v_f * DT
    return np.array(rows)


def write(path: Path, table: np.ndarray) -> None:
    with open(path, "w", newline="\n") as f:
        f.write("time,d,v_l,v_f\n")
        for t, d, vl, vf in table:
            f.write(f"{t:.2f},{d:.4f},{vl:.4f},{vf:.4f}\n")


def main() -> None:
    good = simulate(1, brake_at=None, kp=1.2, kd=2.0, delay=0.0)
    bad = simulate(2, brake_at=4.0, kp=0.8, kd=1.2, delay=0.6)
    write(HERE / "platoon_trace.csv", good)
    write(HERE / "platoon_violation.csv", bad)
    for name, table in (("platoon_trace.csv", good), ("platoon_violation.csv", bad)):
        d = table[:, 1]
        print(f"{name}: {len(table)} rows, d in [{d.min():.2f}, {d.max():.2f}] m")


if __name__ == "__main__":
    main()
