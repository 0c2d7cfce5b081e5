"""The skip-connection variants of the paper, as a wiring table.

Layers are numbered 1..N from the observation (layer 0) to the output (layer N). For
each layer the table lists the lower layers it reads, the *main* input (the layer right
below) first. Timing is not part of the table: when a read happens (the previous tick's
latched value, or the same tick's value inside a macro layer) is decided by the network
and by :class:`minirt.PipelineDAG`, and the audit checks that they agree.
"""

from __future__ import annotations

from .checks import check_positive_int

SKIPS = ("none", "proj-from-obs", "proj-to-action", "proj-to-action-res", "all")
"""Allowed values of ``skip`` (paper section 5.2 and appendix E)."""


def check_skip(skip: str) -> str:
    """Return ``skip`` if it is one of :data:`SKIPS`, else raise ``ValueError``."""
    if skip not in SKIPS:
        raise ValueError(f"skip must be one of {', '.join(map(repr, SKIPS))}; got {skip!r}")
    return skip


def layer_sources(num_layers: int, skip: str = "none") -> tuple[tuple[int, ...], ...]:
    """Which lower layers each layer reads.

    Returns a tuple of length ``num_layers``; entry ``j - 1`` lists the sources of layer
    ``j`` (0 is the observation), main input first.

    - ``none``: layer j reads j-1 only.
    - ``proj-from-obs``: every layer after the first also reads the observation.
    - ``proj-to-action`` (and ``-res``): the output layer also reads the observation and
      every hidden layer.
    - ``all``: every layer reads every lower layer.

    >>> layer_sources(3, "proj-to-action")
    ((0,), (1,), (2, 0, 1))
    """
    check_positive_int("num_layers", num_layers)
    check_skip(skip)
    table = []
    for j in range(1, num_layers + 1):
        extra: list[int] = []
        if skip == "proj-from-obs" and j >= 2:
            extra = [0]
        elif skip in ("proj-to-action", "proj-to-action-res") and j == num_layers:
            extra = list(range(0, j - 1))
        elif skip == "all":
            extra = list(range(0, j - 1))
        table.append((j - 1, *extra))
    return tuple(table)


def default_residual_layers(num_layers: int, skip: str) -> tuple[int, ...]:
    """Layers with an identity residual when every hidden layer has the same width.

    Only ``proj-to-action-res`` has residuals: on hidden layers 2..N-1 (layer 1 changes the
    width from the observation's, and the output layer from the hidden width). Networks
    whose shapes differ declare their own list (see ``net.residual_layers``).
    """
    check_skip(skip)
    if skip != "proj-to-action-res":
        return ()
    return tuple(range(2, num_layers))
