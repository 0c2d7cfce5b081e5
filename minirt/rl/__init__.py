"""Training algorithms with pipelined actors: one readable file each, :mod:`minirt.rl.ppo` (discrete
actions) and :mod:`minirt.rl.sac` (continuous), each with its settings (``Config``, a dataclass) and its
``train``. :data:`ALGOS` is the one list of them that ``python -m minirt train`` and sweep files read."""

import importlib

ALGOS = ("ppo", "sac")
"""The algorithms by name (``--algo``, a sweep file's ``algo``)."""


def algorithm(name: str):
    """The module of the algorithm ``name`` (one of :data:`ALGOS`): its ``Config`` and its ``train``; a
    ``ValueError`` naming the allowed names for another."""
    if name not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}; got {name!r}")
    return importlib.import_module(f".{name}", __name__)
