"""Sweeps and multi-seed studies of ``advtrain`` runs on Ray Tune (the ``distributed`` extra).

Nothing in the rest of the package imports this one: the core never needs Ray. The command is
``advsweep`` (:mod:`adversarial.sweep.cli`); the pieces are the search space
(:mod:`~adversarial.sweep.space`), one trial (:mod:`~adversarial.sweep.trial`), the Tune
experiment (:mod:`~adversarial.sweep.runner`), the leaderboard and best configuration
(:mod:`~adversarial.sweep.leaderboard`) and seed statistics (:mod:`~adversarial.sweep.study`).
"""
