"""Simulated robots: a gymnasium simulator behind the messages a real robot would exchange.

Each robot turns the simulator's state into the observation messages of DESIGN.md's topic table,
turns a command message into the simulator's action, steps, and reports a `StepOutcome`. The
runners in `apc_bridge.runner` put those messages on the wire; the demonstrators in
`apc_bridge.experts` answer them as a node would. Nothing here touches DDS.
"""

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..msgs import Header


class CommandError(ValueError):
    """A command message that cannot become an action: it names what was wrong."""


@dataclass
class StepOutcome:
    reward: float
    terminated: bool
    truncated: bool
    success: bool


@dataclass(frozen=True)
class Topic:
    name: str
    cls: type
    latched: bool = False


class SimRobot:
    """The interface every simulated robot offers (see the module doc)."""

    #: task family, as in the node's config: pointmaze | franka_kitchen | car_racing
    family: str = ""
    #: simulated seconds per step
    dt: float = 0.0
    max_episode_steps: int = 0

    def observation_topics(self) -> list[Topic]:
        raise NotImplementedError

    def command_topic(self, lockstep: bool) -> Topic:
        raise NotImplementedError

    def reset(self) -> None:
        raise NotImplementedError

    def observation_messages(self, header: Header) -> dict[str, Any]:
        raise NotImplementedError

    def latched_messages(self, header: Header) -> dict[str, Any]:
        """Messages published once, transient-local (a map); none by default."""
        return {}

    def action_from_command(self, msg: Any) -> np.ndarray:
        raise NotImplementedError

    def command_from_action(self, action: np.ndarray, header: Header, lockstep: bool) -> Any:
        raise NotImplementedError

    def zero_action(self) -> np.ndarray:
        raise NotImplementedError

    def step(self, action: np.ndarray) -> StepOutcome:
        raise NotImplementedError

    def observation_vector(self) -> np.ndarray:
        """The simulator's own observation after the last reset / step."""
        raise NotImplementedError


def finite_values(values, what: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise CommandError(f"{what} holds a non-finite value: {array.tolist()}")
    return array


TASKS = ("pointmaze", "franka_kitchen", "car_racing")


def make_robot(family: str, **options) -> SimRobot:
    """Build a robot by task family; options go to its constructor (goal, kitchen task, ...)."""
    if family == "pointmaze":
        from .pointmaze import PointMaze

        return PointMaze(**options)
    if family == "franka_kitchen":
        from .kitchen import FrankaKitchen

        return FrankaKitchen(**options)
    if family == "car_racing":
        from .car_racing import CarRacing

        return CarRacing(**options)
    raise ValueError(f"unknown task {family!r}: expected one of {', '.join(TASKS)}")
