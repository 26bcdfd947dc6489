"""The built-in system plugins, each registered under ``adversarial.plugins`` in ``pyproject.toml``.

This folder is installed as the import package ``stl_adversarial_plugins`` (a generic top-level
name such as ``plugins`` may belong to any other distribution): import it under that name. Each
module is what a third-party plugin would look like: one :class:`adversarial.system.System`
subclass plus its baselines and scripted environments. Shared physics lives in private modules
(``stl_adversarial_plugins._vehicle``: longitudinal car dynamics and follower reachability;
``stl_adversarial_plugins._powertrain``: the electric motor's torque limit and efficiency map,
package data in ``data/``; ``stl_adversarial_plugins._chain``: reachability of a chain of
followers, a linear program with a safe bound), imported relatively. The specs the plugins ship live in ``specs/`` at
the repository root and are installed as the data package ``stl_adversarial_plugins.specs`` (see
:func:`spec_file`).

================== ========================================================= ======================
name               class                                                     system
================== ========================================================= ======================
``platoon``        ``stl_adversarial_plugins.platoon:Platoon``               two cars: adversarial
                                                                             leader, defended
                                                                             follower
``platoon-energy`` ``stl_adversarial_plugins.platoon_energy:PlatoonEnergy``  two electric cars
                                                                             commanding torques:
                                                                             distance and energy
``cartpole``       ``stl_adversarial_plugins.cartpole:CartPole``             cart-pole: adversarial
                                                                             friction and a moving
                                                                             target
================== ========================================================= ======================
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

__all__ = ["spec_file"]

SPECS = "stl_adversarial_plugins.specs"


def spec_file(name: str) -> Path:
    """The path of spec ``name`` shipped with the built-in plugins (``specs/NAME`` in the repo).

    The same file in the source tree (an editable install maps the package onto ``specs/``) and
    in an installed wheel, where it is package data.

    Example:
        >>> spec_file("platoon.stl").read_text().count("require")
        1
    """
    # files() gives a pathlib.Path for a package on disk (pip never installs zipped packages).
    return Path(str(files(SPECS).joinpath(name)))
