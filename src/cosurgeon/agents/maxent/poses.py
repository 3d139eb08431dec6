"""Where the demonstrations grasp and release: :class:`KeyPoses`, read off their observations by training and
kept in the checkpoint."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["KeyPoses"]


@dataclass(frozen=True)
class KeyPoses:
    """Where the demonstrations grasp and release, read off their observations.

    The cells of these poses are where the transition model lets ``close`` grasp and ``open`` place. The offsets set
    the sub-cell servo targets of :class:`MaxEntIRLPolicy`, relative to the live observation.
    """

    grasp_tip: tuple[float, float, float]
    """Mean tool-tip position at the grasp [m]."""
    release_tip: tuple[float, float, float]
    """Mean tool-tip position at the release [m]."""
    grasp_offset: tuple[float, float, float]
    """Mean tip minus grasp-tab position at the grasp [m] (the jaw tips go below the tab centre)."""
    release_height: float
    """Mean tip height above the goal peg's top at the release [m]; the peg is then inside the hole."""
