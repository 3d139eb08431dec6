"""Who a simulated study's participants are: their seeds, their parameters, and the operator of each of their trials.

The study seed draws each participant's seed (:func:`simulated_seeds`, which randomises their block order) and their
parameters (:class:`~cosurgeon.operators.population.SurgeonPopulation`, :func:`simulated_participants`). A
:class:`ParticipantSource` says where the parameters and the operators come from; :class:`SurgeonSource`, the
simulated surgeons, is the documented one.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeVar, cast, runtime_checkable
from typing import Protocol as TypingProtocol

import numpy as np

if TYPE_CHECKING:
    from cosurgeon.operators.base import Operator
    from cosurgeon.operators.simulated import SurgeonFactory, SurgeonParams

__all__ = ["ParticipantSource", "SurgeonSource", "simulated_participants", "simulated_seeds", "stored_params"]

#: A participant's parameters, as a source gives them (a dataclass instance or a dict).
P = TypeVar("P")


def simulated_seeds(study_seed: int, participants: int) -> list[int]:
    """The block-order seeds of a simulated study's participants (the same study seed gives the same seeds)."""
    return [int(x) for x in np.random.SeedSequence(study_seed).generate_state(participants)]


def simulated_participants(study_seed: int, participants: int) -> list[tuple[int, SurgeonParams]]:
    """The simulated participants of a study: ``(block-order seed, SurgeonParams)`` for each, as
    :func:`cosurgeon.study.runner.run_study` draws them (the same study seed gives the same people)."""
    from cosurgeon.operators.population import SurgeonPopulation

    params = SurgeonPopulation(study_seed).sample(participants)
    return list(zip(simulated_seeds(study_seed, participants), params, strict=True))


@runtime_checkable
class ParticipantSource(TypingProtocol[P]):
    """Where a simulated study's participants come from: who they are, and the operator for each of their trials.

    :func:`~cosurgeon.study.runner.run_study` asks it once for the participants (their parameters are stored in the
    database) and for a fresh operator before every trial, as :func:`~cosurgeon.study.runner.run_person` is given its
    ``make_operator``. With several workers it is sent to other processes, so it must be picklable.
    :class:`SurgeonSource` is the documented one.
    """

    def participants(self, study_seed: int, n: int) -> Sequence[P]:
        """The parameters of ``n`` participants, the same for the same ``study_seed``: dataclass instances (stored
        as their fields) or dicts."""
        ...

    def operator(self, params: P) -> Operator:
        """A fresh operator for one trial of the participant with ``params``."""
        ...

    def describe(self) -> dict[str, Any]:
        """JSON-ready settings, recorded in the study's ``config`` under ``surgeons``."""
        ...


def _default_factory() -> SurgeonFactory:
    from cosurgeon.operators.simulated import SurgeonFactory

    return SurgeonFactory()


@dataclass(frozen=True)
class SurgeonSource:
    """The simulated surgeons: participants drawn from
    :class:`~cosurgeon.operators.population.SurgeonPopulation` with the study seed (as :func:`simulated_participants`
    draws them), each made by ``factory``, a :class:`~cosurgeon.operators.simulated.SurgeonFactory` (the same people
    with some assumptions changed; default: the documented model)."""

    factory: SurgeonFactory = field(default_factory=_default_factory)

    def participants(self, study_seed: int, n: int) -> list[SurgeonParams]:
        """``n`` surgeons' :class:`~cosurgeon.operators.simulated.SurgeonParams`, the factory's changes applied."""
        return [self.factory.params(p) for _, p in simulated_participants(study_seed, n)]

    def operator(self, params: SurgeonParams) -> Operator:
        """A fresh :class:`~cosurgeon.operators.simulated.SimulatedSurgeon` for one trial, from :meth:`participants`'
        parameters (the factory's changes are already in them: its scales must not be applied twice)."""
        from cosurgeon.operators.simulated import SimulatedSurgeon

        return SimulatedSurgeon(params, pedal_modes=self.factory.pedal_modes)

    def describe(self) -> dict[str, Any]:
        """The factory's settings."""
        from cosurgeon.provenance import config_dict

        return config_dict(self.factory)


def stored_params(params: object) -> dict[str, Any]:
    """A participant's parameters as stored: a dataclass's fields, or a dict as is."""
    if dataclasses.is_dataclass(params) and not isinstance(params, type):
        return dataclasses.asdict(params)
    return dict(cast("Mapping[str, Any]", params))
