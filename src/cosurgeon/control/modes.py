"""The control modes of the paper's Table I, the take-over pedal, and who commands the wrist (yaw) and the jaw.

The paper's Table I:

| mode    | approaching the target                | near the target (pick and place) |
|---------|---------------------------------------|----------------------------------|
| `sup`   | operator + agent, eqs. (1)-(2)         | operator + agent, eqs. (1)-(2)    |
| `seg-s` | operator + agent, eqs. (1)-(2)         | operator alone                   |
| `seg-a` | agent alone                           | operator alone                   |
| `fc`    | operator alone (tremor-filtered)      | operator alone (tremor-filtered) |

"Near" means within ``near_radius`` (horizontally) of the current target: the grasp tab while the tool is empty, the
goal peg while it holds the block; a tool that was near stays near out to ``near_exit_radius`` (hysteresis, in
:class:`~cosurgeon.control.controller.SharedController`). The pedal: "we allow the operator to switch back to manual
by pressing a pedal" (Sec. III-A), in any mode; here it latches for the rest of the trial.

Table I says "operator + agent" for the whole tool, but eq. (1) blends displacements; it says nothing about the jaw,
which is open or closed and cannot be blended. The wrist and jaw rules are therefore explicit choices
(:data:`YAW_RULES`, :data:`JAW_RULES`):

- yaw ``"blend"``: the yaw increment is blended like the translation, ``(1 + k) dyaw_h + (1 - k) dyaw_a``;
  ``"leader"``: it follows whoever has the larger weight (the operator when ``k >= 0.5``);
- jaw ``"last-change"``: the jaw follows the agent's command until the operator asks for a change (closes an
  open jaw or opens a closed one), then the operator's until the agent asks for one: whoever asked last decides, so
  either can grasp or release at any time; ``"leader"``: the jaw follows whoever has the larger weight;
  ``"human"``: the operator's alone.

Where the law is the operator alone or the agent alone, both follow that one, except the jaw in the SEG modes
(``SharedControlConfig.seg_jaw = "hold"``): the paper gives segmented control's physical interactions, "picking up
and placing down the block", to the human near the target, and the agent's segments are movements ("the approach and
repositioning of the block", Sec. III-A); so the jaw is the operator's where the operator alone drives and is held as
it was during a movement segment.
"""

from __future__ import annotations

from typing import Literal, TypeGuard, get_args

from cosurgeon.errors import ConfigError

__all__ = [
    "JAW_RULES",
    "MODES",
    "SEG_JAW_RULES",
    "YAW_RULES",
    "Law",
    "Mode",
    "as_mode",
    "check_choice",
    "is_mode",
    "mode_law",
]

#: A control mode of Table I: the one definition; :data:`MODES` lists it.
Mode = Literal["sup", "seg-s", "seg-a", "fc"]
Law = Literal["blend", "human", "agent"]
#: The modes in the paper's order.
MODES: tuple[Mode, ...] = get_args(Mode)
JAW_RULES: tuple[str, ...] = ("last-change", "leader", "human")
YAW_RULES: tuple[str, ...] = ("blend", "leader")
#: Who commands the jaw in SEG-S and SEG-A (:attr:`~cosurgeon.control.controller.SharedControlConfig.seg_jaw`).
SEG_JAW_RULES: tuple[str, ...] = ("hold", "operator", "law")


def check_choice(name: str, value: str, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of ``choices``, else a :class:`~cosurgeon.errors.ConfigError` naming them."""
    if value not in choices:
        raise ConfigError(f"unknown {name} {value!r}; use one of {', '.join(choices)}")
    return value


def is_mode(value: object) -> TypeGuard[Mode]:
    """Whether ``value`` is one of :data:`MODES`."""
    return value in MODES


def as_mode(value: str) -> Mode:
    """``value`` as a :data:`Mode`, or a :class:`~cosurgeon.errors.ConfigError` naming the modes.

    Where a mode arrives as text (a command line, a protocol, a stored trial), this is the one check.

    >>> as_mode("seg-a")
    'seg-a'
    >>> as_mode("SUP")
    Traceback (most recent call last):
    ...
    cosurgeon.errors.ConfigError: unknown mode 'SUP'; use one of sup, seg-s, seg-a, fc
    """
    if not is_mode(value):
        raise ConfigError(f"unknown mode {value!r}; use one of {', '.join(MODES)}")
    return value


def mode_law(mode: Mode, near: bool, pedal_latched: bool) -> Law:
    """Which law drives the tool: ``"blend"`` (eqs. 1-2), ``"human"`` or ``"agent"`` (Table I plus the pedal).

    Args:
        mode: ``"sup"``, ``"seg-s"``, ``"seg-a"`` or ``"fc"``.
        near: the tool is near its current target (pick and place).
        pedal_latched: the take-over pedal has been pressed in this trial.
    """
    as_mode(mode)
    if pedal_latched or mode == "fc":
        return "human"
    if mode == "sup":
        return "blend"
    if near:
        return "human"
    return "blend" if mode == "seg-s" else "agent"
