"""The built-in system plugins, each registered under ``adversarial.plugins`` in ``pyproject.toml``.

Each module is what a third-party plugin would look like: one :class:`adversarial.system.System`
subclass plus its baselines and scripted environments. Shared physics lives in private modules
(``plugins._vehicle``: longitudinal car dynamics and follower reachability).

============ ============================== ==================================================
name         class                          system
============ ============================== ==================================================
``platoon``  ``plugins.platoon:Platoon``    two cars: adversarial leader, defended follower
``cartpole`` ``plugins.cartpole:CartPole``  cart-pole: adversarial friction and moving target
============ ============================== ==================================================
"""
