"""A participant's schedule: the seed of every trial slot, when a block is complete, and which slot comes next.

A participant's realised block order comes from their seed. Trial ``i`` of a participant uses the seed
``hash(study seed, participant, i)`` (:func:`trial_seed`; :func:`slot_seed` for blocks of several trials and blocks
that repeat until successes), which fixes its random start and the operator's per-trial randomness. The slot to run
next follows from the participant's stored trials alone (:func:`next_slot`), by the one block-completion rule
(:func:`block_remaining`), so an interrupted study resumes exactly where it stopped.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cosurgeon.errors import ConfigError
from cosurgeon.study.participants import simulated_participants
from cosurgeon.study.protocol import Block, Protocol, TrialSpec

__all__ = [
    "attempt_seed",
    "block_remaining",
    "next_slot",
    "only_modes",
    "person_seed",
    "planned_trials",
    "slot_seed",
    "trial_seed",
    "trials_by_block",
]


def trial_seed(study_seed: int, participant: int, trial_index: int) -> int:
    """Deterministic per-trial seed of a block with a fixed number of trials (by the trial's running index)."""
    return int(np.random.SeedSequence([study_seed, participant, trial_index]).generate_state(1)[0])


def slot_seed(study_seed: int, participant: int, block: int, attempt: int, repeated: bool) -> int:
    """The seed of a trial slot, by its block and its number within the block (never by outcomes of other blocks).

    A block that repeats until successes: :func:`attempt_seed`. A fixed block: :func:`trial_seed` of the block index
    for its first trial (which is the running index in protocols of one-trial blocks, as the dVRK protocol's), and of
    ``(block, trial)`` for the others. So skipping or repeating other blocks never changes a slot's seed.
    """
    if repeated:
        return attempt_seed(study_seed, participant, block, attempt)
    if attempt == 0:
        return trial_seed(study_seed, participant, block)
    return int(np.random.SeedSequence([study_seed, participant, 7_334, block, attempt]).generate_state(1)[0])


def attempt_seed(study_seed: int, participant: int, block: int, attempt: int) -> int:
    """Deterministic seed of an attempt in a block that repeats until successes, by its block and attempt number.

    Not by the running trial index: that depends on how many attempts the earlier blocks took, so two studies of the
    same people that differ in one mode (a prediction variant) would give every later block other seeds. Keyed by
    (block, attempt), the later blocks keep their seeds, and the variants stay a paired comparison.
    """
    return int(np.random.SeedSequence([study_seed, participant, 7_333, block, attempt]).generate_state(1)[0])


def person_seed(study_seed: int, participant: int) -> int:
    """The randomisation seed of a person's block order."""
    return int(np.random.SeedSequence([study_seed, 7_919, participant]).generate_state(1)[0])


# --------------------------------------------------------------------------------------- block completion
def block_remaining(block: Block, rows: Sequence[Mapping[str, Any]]) -> int:
    """The fewest trials ``block`` still needs, given its stored trials ``rows``; 0 when the block is complete.

    A fixed block needs its ``trials``. A block that repeats until ``until_successes`` successes is complete with
    them or after ``max_attempts`` attempts; before that it needs at least one more trial per missing success.
    """
    if block.until_successes:
        got = sum(int(r["success"]) for r in rows)
        if got >= block.until_successes or len(rows) >= block.max_attempts:
            return 0
        return min(block.until_successes - got, block.max_attempts - len(rows))
    return max(0, block.trials - len(rows))


def trials_by_block(done: Sequence[Mapping[str, Any]]) -> dict[int, list[Mapping[str, Any]]]:
    """A participant's stored trials grouped by their block index, each group in stored order."""
    by_block: dict[int, list[Mapping[str, Any]]] = {}
    for t in done:
        by_block.setdefault(int(t["block"]), []).append(t)
    return by_block


def next_slot(blocks: list[Block], done: Sequence[Mapping[str, Any]]) -> tuple[int, TrialSpec] | None:
    """The block index and spec of the next trial, given the participant's stored trials (in order), or None."""
    by_block = trials_by_block(done)
    for i, b in enumerate(blocks):
        if block_remaining(b, by_block.get(i, [])):
            return i, TrialSpec(i, b.phase, b.mode, b.target, b.obstacle)
    return None


def only_modes(blocks: list[Block], modes: Sequence[str] | None) -> list[Block]:
    """``blocks`` with the test blocks of modes outside ``modes`` emptied (no trial; training blocks always run).

    They stay in the order, so every other block keeps its index, and so its trials their seeds
    (:func:`slot_seed`): a study of some modes runs the very trials the full study runs for them."""
    if modes is None:
        return blocks
    keep = set(modes)
    return [b if b.phase != "test" or b.mode in keep else dataclasses.replace(b, trials=0, until_successes=0)
            for b in blocks]  # fmt: skip


def planned_trials(protocol: Protocol, study_seed: int, participants: int) -> list[dict[str, Any]]:
    """Every trial slot of a fixed-length protocol (no repeat-until-success blocks), with the seed
    :func:`cosurgeon.study.runner.run_study` gives it: ``participant``, ``index``, ``spec`` (:class:`TrialSpec`),
    ``seed`` and ``params``.

    Raises:
        ConfigError: the protocol repeats blocks until successes, so its slots depend on the outcomes.
    """
    out: list[dict[str, Any]] = []
    for p, (pseed, params) in enumerate(simulated_participants(study_seed, participants)):
        index = 0
        for i, b in enumerate(protocol.blocks(int(pseed))):
            if b.until_successes:
                raise ConfigError(f"protocol {protocol.name!r} repeats blocks until successes; its slots are not fixed")
            for j in range(b.trials):
                spec = TrialSpec(i, b.phase, b.mode, b.target, b.obstacle)
                seed = slot_seed(study_seed, p, i, j, False)
                out.append({"participant": p, "index": index, "spec": spec, "seed": seed, "params": params})
                index += 1
    return out
