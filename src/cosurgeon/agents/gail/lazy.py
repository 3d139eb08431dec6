"""The GAIL family's optional PyTorch (the ``learn`` extra), imported when first needed.

PyTorch and Stable-Baselines3 objects stay ``Any`` in this package's signatures: they are imported lazily, so that
``cosurgeon.agents.gail`` (and acting from a checkpoint, :class:`~cosurgeon.agents.gail.GAILPolicy`) works without them.
"""

from __future__ import annotations

from typing import Any

from cosurgeon.errors import require


def torch() -> Any:
    """The ``torch`` module (Any: imported lazily).

    Raises:
        MissingExtraError: PyTorch is not installed.
    """
    return require("torch", "learn", what="GAIL")
