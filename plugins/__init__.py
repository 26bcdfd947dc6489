"""The built-in system plugins, each registered under ``adversarial.plugins`` in ``pyproject.toml``.

Each module is what a third-party plugin would look like: one :class:`adversarial.system.System`
subclass plus its baselines and scripted environments. Shared physics lives in private modules
(``plugins._vehicle``: longitudinal car dynamics and follower reachability; ``plugins._powertrain``:
the electric motor's torque limit and efficiency map, package data in ``plugins/data``).

================== ========================================= =======================================
name               class                                     system
================== ========================================= =======================================
``platoon``        ``plugins.platoon:Platoon``               two cars: adversarial leader, defended
                                                             follower
``platoon-energy`` ``plugins.platoon_energy:PlatoonEnergy``  two electric cars commanding torques:
                                                             distance and energy
================== ========================================= =======================================
"""
