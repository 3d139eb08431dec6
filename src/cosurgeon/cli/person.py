"""A person (or the simulated surgeon standing in for one) on a ``crtk:<ARM>`` robot, with the experimenter's
console: what ``study run --participant N --robot crtk:<ARM>`` and ``demos record --robot crtk:<ARM>`` share.

Thin: it builds the robot (:func:`cosurgeon.robots.registry.make_robot` with its scene source), the console
(:class:`cosurgeon.trial.console.ExperimenterConsole` on the terminal's keys or a script) and the operator.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import Operator
from cosurgeon.operators.registry import DEVICES, device_operator, make_operator
from cosurgeon.trial.console import ExperimenterConsole

__all__ = ["ClickPrompter", "PersonOnRobot", "cooked", "person_on_robot_options"]

F = TypeVar("F", bound=Callable[..., Any])
T = TypeVar("T")

if TYPE_CHECKING:
    _ParamType = click.ParamType[Any, Any]
else:
    _ParamType = click.ParamType


@dataclass(frozen=True)
class PersonOnRobot:
    """The robot, its scene source and the console's keys of a person's trials on a ``crtk:<ARM>`` robot."""

    robot_spec: str
    scene: str = "inferred"
    confirm: bool = True
    console_keys: Path | None = None
    registration: Path | None = None

    def robot_kwargs(self) -> dict[str, Any]:
        """What :func:`cosurgeon.robots.registry.make_robot` gets besides the task: the scene source and the
        registration (read and checked for the arm; a real arm refuses to start without one)."""
        from cosurgeon.cli.trial import robot_registration

        kwargs = robot_registration(self.robot_spec, self.registration)
        if self.scene != "inferred":
            return {**kwargs, "scene": "topic"}
        from cosurgeon.robots.scene import InferredSceneConfig

        return {**kwargs, "scene": "inferred", "scene_config": InferredSceneConfig(confirm_placement=self.confirm)}

    def make_robot(self, target: str, obstacle: str, cfg: Any) -> Any:
        """The trial's robot (``cfg``: the shared-control settings, for the control period and speed)."""
        from cosurgeon.robots.registry import make_robot

        return make_robot(self.robot_spec, target, obstacle, cfg.control_dt, cfg.max_speed, **self.robot_kwargs())

    @contextlib.contextmanager
    def console(self) -> Iterator[ExperimenterConsole]:
        """The experimenter's console: on a console script (no display), or the terminal's keys (cbreak mode while
        it is open) with the live display on stderr."""
        from cosurgeon.trial.console import ScriptedKeys, TerminalKeys, read_console_script

        if self.console_keys is not None:
            yield ExperimenterConsole(ScriptedKeys(read_console_script(self.console_keys)))
            return
        from rich.console import Console

        with TerminalKeys() as keys:
            yield ExperimenterConsole(keys, Console(stderr=True))

    def record(self, operator: str) -> dict[str, Any]:
        """What a study database records about it."""
        out = {"robot": self.robot_spec, "scene": self.scene, "confirm_placement": self.confirm, "device": operator}
        return {**out, "registration": None if self.registration is None else str(self.registration)}

    @staticmethod
    def operator(spec: str) -> Operator:
        """The operator a person drives with: an input device (:data:`DEVICES`), or ``simulated``, the simulated
        surgeon standing in for a person in a rehearsal (or an input log, replayed)."""
        return device_operator(spec) if spec in DEVICES else make_operator(spec)


def cooked(keys: Any) -> contextlib.AbstractContextManager[Any]:
    """The terminal in its normal mode for a form (the console's key reader paused), if the keys come from it."""
    suspended = getattr(keys, "suspended", None)
    return suspended() if callable(suspended) else contextlib.nullcontext()


def person_on_robot_options(f: F) -> F:
    """Add what a person's trials on a ``crtk:<ARM>`` robot take (``study run --participant N``, ``demos record``):
    ``--scene``, ``--confirm-placement/--auto-placement``, ``--console-keys`` and ``--registration``; the command
    receives ``scene``, ``confirm_placement``, ``console_keys`` and ``registration``."""
    f = click.option(
        "--registration",
        type=click.Path(dir_okay=False, path_type=Path),
        default=None,
        help="A person on a crtk robot: the arm's registration to the peg board (`cosurgeon dvrk register --out "
        "FILE`); a real arm needs it.",
    )(f)
    f = click.option(
        "--console-keys",
        type=click.Path(dir_okay=False, path_type=Path),
        default=None,
        help="A person on a crtk robot: the experimenter's console reads this script ('WHEN KEY' lines: a time [s], "
        "start or pending) instead of the terminal's keys (rehearsals, tests).",
    )(f)
    f = click.option(
        "--confirm-placement/--auto-placement",
        default=True,
        show_default=True,
        help="A person on a crtk robot with the inferred scene: a placement counts once the experimenter confirms it "
        "(key y), or at once.",
    )(f)
    f = click.option(
        "--scene",
        type=click.Choice(["inferred", "topic"]),
        default="inferred",
        show_default=True,
        help="A person on a crtk robot: the block's state inferred from the board and the jaw (no tracker), or from "
        "a scene source on /<ARM>/cosurgeon/scene (a tracker, the virtual dVRK's physics).",
    )(f)
    return f


class _Answer(_ParamType):
    """An answer typed at the prompt, checked by a parse function; a refused one is asked again with its message."""

    name = "rating"

    def __init__(self, parse: Callable[[Any], Any]) -> None:
        self.parse = parse

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        try:
            return self.parse(value)
        except ConfigError as exc:
            self.fail(str(exc), param, ctx)


class ClickPrompter:
    """A :class:`cosurgeon.study.forms.Prompter` at the terminal; ``err`` sends the prompts to stderr (for --json)."""

    def __init__(self, err: bool = False) -> None:
        self.err = err

    def say(self, text: str) -> None:
        click.echo(text, err=self.err)

    def ask(self, question: str, parse: Callable[[Any], T]) -> T:
        answer: T = click.prompt(question, type=_Answer(parse), err=self.err)
        return answer

    def choose(
        self, question: str, options: Sequence[str], *, show_options: bool = True, case_sensitive: bool = True
    ) -> str:
        choice = click.Choice(list(options), case_sensitive=case_sensitive)
        picked: str = click.prompt(question, type=choice, show_choices=show_options, err=self.err)
        return picked
