"""What the report measures: its dependent variables with their units, the modes in order, their colours, and the
definition of every number it shows."""

from __future__ import annotations

__all__ = ["BLOCK_DV", "DVS"]

DVS: dict[str, str] = {
    "completion_time": "completion time, placed trials [s]",
    "success": "success rate",
    "hand_path": "hand path, master side [m]",
    "human_contribution": "human contribution, tool side [m]",
    "human_input": "human input |dx_h|, tool side [m]",
    "clutch_time": "clutch time [s]",
}
#: Studies whose blocks repeat attempts until three successes (the simulation protocol) also get this DV.
BLOCK_DV = ("block_time", "block time, every attempt until three successes [s]")
_INPUTS = ("hand_path", "human_contribution", "human_input")
_MODE_ORDER = ("sup", "seg-s", "seg-a", "fc")
# Colour-blind-safe (Okabe-Ito), one per mode in every figure.
_COLOURS = {"sup": "#0072B2", "seg-s": "#E69F00", "seg-a": "#009E73", "fc": "#D55E00"}

_DEFINITIONS: dict[str, str] = {
    "success": "block on the goal peg without any failure event (collision, drop, off_board, workspace); the paper: "
    "'the relocation of the block from the starting peg to the goal peg without failures'",
    "placed": "block on the goal peg, failures or not",
    "completion_time": "time until the block was placed [s], over placed trials only; a timeout is censored",
    "block_time": "simulation protocol: the time a participant took to complete a mode's block, i.e. the sum of all "
    "its attempts until three succeeded (failed and timed-out attempts included); the paper: 'The participants were "
    "required to complete three successful peg transfers with each controller'",
    "hand_path": "master-side hand path while the clutch is released, unscaled [m]",
    "human_contribution": "tool motion the human contributed under the active law, sum(w_h |dx_h|) [m]",
    "human_input": "path length of the filtered, scaled human command in tool space, sum(|dx_h|) [m]",
    "obstacle_interactions": "contacts begun with the physical obstacle; likelihood = fraction of physical-obstacle "
    "trials with at least one",
    "agent_rescues": "each agent trial beside the agent alone from the same start (idle operator, same loop): "
    "rescued = the shared trial succeeded where the agent alone failed; lost = the reverse",
}
