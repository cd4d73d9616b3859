"""Running a simulated robot on ROS 2 topics: lock-step (simulation) or free-running (hardware-like).

Stamps and the lock-step protocol. Every observation the bridge publishes carries a header stamp
that names it; in lock-step that stamp is simulated time, `start + tick * dt`, with `tick`
counting every observation since the bridge started (resets included), so no two observations
share a stamp. For each observation the bridge also publishes a StepFeedback with the same stamp.
Then:

1. publish observation t (all observation topics), then StepFeedback(stamp t);
2. wait for a command whose header stamp is t (TwistStamped / JointState);
   - a command stamped with an earlier step is late: it is reported and dropped, never applied
     to step t; one stamped with a step not yet published is reported and dropped;
   - a malformed command (wrong joint names, wrong length, NaN) is reported and dropped;
   - no good command within `command_timeout`: the zero command is applied, and that is logged;
3. step the simulator once, publish observation t+1 and its StepFeedback (reward, terminated,
   truncated, success, step = steps in the episode so far);
4. after a terminated or truncated step, reset and publish the new episode's first observation
   (StepFeedback.step = 0); no command is awaited for the final observation of an episode.

Lock-step with `rate_hz` given: as above, and observation t+1 is published no earlier than
1 / rate_hz after observation t (the pace of a robot; the node's command latency is then measured
without the simulator waiting back to back).

Free-running: a timer at `rate_hz` (default 1 / dt, real time) steps the simulator with the
newest unstamped command (Twist / Float64MultiArray), or with zero when none arrived within
`command_timeout`; observations are stamped with the wall clock.
"""

import logging
import queue
import threading
import time
from dataclasses import dataclass, field

from .envs import CommandError, SimRobot
from .msgs import Clock, Header, StepFeedback, Time
from .transport import LATCHED, RELIABLE, resolve

log = logging.getLogger(__name__)


@dataclass
class Counters:
    """What happened on the wire, for logs and tests."""

    steps: int = 0
    episodes: int = 0
    timeouts: int = 0
    late_commands: int = 0
    future_commands: int = 0
    rejected_commands: int = 0
    # lock-step: seconds from publishing observation t to receiving the command stamped t
    latencies: list = field(default_factory=list)
    # time.monotonic() at each observation's publication (lock-step pacing, tests)
    published: list = field(default_factory=list)
    returns: list = field(default_factory=list)
    successes: list = field(default_factory=list)


class RateLimitedLog:
    """Log the first few occurrences of a kind of warning, then every `every`-th."""

    def __init__(self, first: int = 5, every: int = 100):
        self.first, self.every = first, every
        self.seen: dict[str, int] = {}

    def warning(self, kind: str, message: str, *args) -> None:
        n = self.seen.get(kind, 0) + 1
        self.seen[kind] = n
        if n <= self.first or n % self.every == 0:
            log.warning(message + (f" (x{n})" if n > self.first else ""), *args)


class RobotBridge:
    """One simulated robot under one namespace (see the module doc for the protocol)."""

    def __init__(
        self,
        robot: SimRobot,
        transport,
        namespace: str = "",
        lockstep: bool = True,
        command_timeout: float = 1.0,
        rate_hz: float | None = None,
        episodes: int | None = None,
        publish_clock: bool = False,
        trajectory=None,
    ):
        self.robot = robot
        self.transport = transport  # owns the readers: they live as long as this bridge
        self.namespace = namespace
        self.lockstep = lockstep
        self.command_timeout = command_timeout
        self.rate_hz = rate_hz or 1.0 / robot.dt
        # lock-step with a rate: observations at most `rate_hz` per second (a robot's pace)
        self.lockstep_rate_hz = rate_hz if lockstep else None
        self.episodes = episodes
        # an open text file: one CSV row per step (episode, step, reward, the simulator's own
        # observation after it, `;`-separated), for analyses the node's logs cannot make
        self.trajectory = trajectory
        if trajectory is not None:
            trajectory.write("episode,step,reward,observation\n")
        self.counters = Counters()
        self.stop_event = threading.Event()
        self._warn = RateLimitedLog()
        self._commands: queue.Queue = queue.Queue()
        self._latest = None  # free-running: (receive time, action)
        self._tick = 0
        self._start_ns = time.time_ns()

        self._publish = {
            topic.name: transport.publisher(
                resolve(namespace, topic.name), topic.cls, LATCHED if topic.latched else RELIABLE
            )
            for topic in robot.observation_topics()
        }
        self._publish_feedback = transport.publisher(resolve(namespace, "/apc/step"), StepFeedback)
        # lock-step: simulated time on /clock (one bridge of several publishes it), so a node with
        # use_sim_time stamps its own messages in it
        self._publish_clock = (
            transport.publisher("/clock", Clock) if publish_clock and lockstep else None
        )
        command = robot.command_topic(lockstep)
        self.command_name = resolve(namespace, command.name)
        transport.subscribe(self.command_name, command.cls, self._on_command)

    # --- receiving ------------------------------------------------------------------------
    def _on_command(self, msg) -> None:
        try:
            action = self.robot.action_from_command(msg)
        except CommandError as err:
            self.counters.rejected_commands += 1
            self._warn.warning("rejected", "%s: rejected command: %s", self.command_name, err)
            return
        if self.lockstep:
            self._commands.put((msg.header.stamp.to_ns(), action, time.perf_counter()))
        else:
            self._latest = (time.monotonic(), action)

    # --- publishing -----------------------------------------------------------------------
    def stamp_ns(self, tick: int) -> int:
        if self.lockstep:
            return self._start_ns + round(tick * self.robot.dt * 1e9)
        return time.time_ns()

    def _publish_observation(self, outcome=None) -> int:
        stamp_ns = self.stamp_ns(self._tick)
        header = Header(stamp=Time.from_ns(stamp_ns))
        if self._publish_clock is not None:
            self._publish_clock.publish(Clock(clock=Time.from_ns(stamp_ns)))
        for name, msg in self.robot.observation_messages(header).items():
            if name in self._publish:
                self._publish[name].publish(msg)
        feedback = StepFeedback(
            header=header,
            episode=self.counters.episodes,
            step=self.robot.steps,
        )
        if outcome is not None:
            feedback.reward = outcome.reward
            feedback.terminated = outcome.terminated
            feedback.truncated = outcome.truncated
            feedback.success = outcome.success
        self._publish_feedback.publish(feedback)
        self._published_at = time.perf_counter()
        self.counters.published.append(time.monotonic())
        return stamp_ns

    def publish_latched(self) -> None:
        header = Header(stamp=Time.from_ns(self.stamp_ns(0)))
        for name, msg in self.robot.latched_messages(header).items():
            self._publish[name].publish(msg)

    # --- the loop -------------------------------------------------------------------------
    def wait_command(self, stamp_ns: int):
        """The action for the observation stamped `stamp_ns`, or zero after the timeout."""
        deadline = time.monotonic() + self.command_timeout
        while not self.stop_event.is_set():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            try:
                stamp, action, arrived = self._commands.get(timeout=min(remaining, 0.1))
            except queue.Empty:
                continue
            if stamp == stamp_ns:
                self.counters.latencies.append(arrived - self._published_at)
                return action
            if stamp < stamp_ns:
                self.counters.late_commands += 1
                self._warn.warning(
                    "late",
                    "%s: late command for stamp %d while waiting for %d: dropped",
                    self.command_name, stamp, stamp_ns,
                )
            else:
                self.counters.future_commands += 1
                self._warn.warning(
                    "future",
                    "%s: command for stamp %d, which was never published (waiting for %d): dropped",
                    self.command_name, stamp, stamp_ns,
                )
        if not self.stop_event.is_set():
            self.counters.timeouts += 1
            self._warn.warning(
                "timeout",
                "%s: no command for stamp %d within %.3f s: applying zero",
                self.command_name, stamp_ns, self.command_timeout,
            )
        return self.robot.zero_action()

    def _free_running_action(self):
        latest = self._latest
        if latest is None or time.monotonic() - latest[0] > self.command_timeout:
            if latest is not None:
                self._warn.warning(
                    "stale", "%s: newest command is older than %.3f s: applying zero",
                    self.command_name, self.command_timeout,
                )
            return self.robot.zero_action()
        return latest[1]

    def wait_for_node(self, timeout: float | None = None) -> bool:
        """Lock-step: block until /apc/step and every observation topic have a subscriber, so
        that the first observation is not published into the void while discovery runs."""
        deadline = None if timeout is None else time.monotonic() + timeout
        announced = False
        while not self.stop_event.is_set():
            needed = [self._publish_feedback] + [
                self._publish[t.name] for t in self.robot.observation_topics() if not t.latched
            ]
            if all(p.subscriber_count() > 0 for p in needed):
                return True
            if deadline is not None and time.monotonic() > deadline:
                return False
            if not announced:
                log.info("%s: waiting for a node subscribed to %s", self.namespace or "/",
                         resolve(self.namespace, "/apc/step"))
                announced = True
            time.sleep(0.02)
        return False

    def run(self) -> Counters:
        if self.lockstep:
            self.wait_for_node()
        self._start_ns = time.time_ns()
        self.robot.reset()
        self.publish_latched()
        episode_return = 0.0
        stamp = self._publish_observation()
        next_tick_time = time.monotonic()
        while not self.stop_event.is_set():
            if self.lockstep:
                action = self.wait_command(stamp)
                if self.stop_event.is_set():
                    break
                if self.lockstep_rate_hz:
                    next_tick_time += 1.0 / self.lockstep_rate_hz
                    time.sleep(max(0.0, next_tick_time - time.monotonic()))
            else:
                next_tick_time += 1.0 / self.rate_hz
                time.sleep(max(0.0, next_tick_time - time.monotonic()))
                action = self._free_running_action()
            outcome = self.robot.step(action)
            self.counters.steps += 1
            episode_return += outcome.reward
            if self.trajectory is not None:
                obs = ";".join(f"{v:.4f}" for v in self.robot.observation_vector())
                self.trajectory.write(
                    f"{self.counters.episodes},{self.robot.steps},{outcome.reward:.6f},{obs}\n")
            self._tick += 1
            stamp = self._publish_observation(outcome)
            if outcome.terminated or outcome.truncated:
                c = self.counters
                c.returns.append(episode_return)
                c.successes.append(outcome.success)
                log.info(
                    "%s episode %d: return %.2f, %d steps, %s",
                    self.namespace or "/", c.episodes, episode_return, self.robot.steps,
                    "success" if outcome.success else ("terminated" if outcome.terminated else "truncated"),
                )
                c.episodes += 1
                episode_return = 0.0
                if self.episodes is not None and c.episodes >= self.episodes:
                    break
                self.robot.reset()
                self._tick += 1
                stamp = self._publish_observation()
        return self.counters

    def stop(self) -> None:
        self.stop_event.set()
