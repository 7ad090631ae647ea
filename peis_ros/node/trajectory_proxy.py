"""
The FollowJointTrajectory proxy of a trajectory channel: shapes each goal, forwards it.

An action server (``<channel>.action_server``, default ``~/follow_joint_trajectory``: remap it
to what MoveIt's controller manager is configured with) takes a goal, shapes its trajectory
like the channel's topic (:class:`peis_ros.node.trajectory_channel.TrajectoryShaping`) and
sends the goal, tolerances unchanged, to the controller's action server
(``<channel>.controller_action``). It is accepted if and only if the controller accepts it;
the controller's feedback is relayed as it comes, a cancel is forwarded, and the goal ends
as the controller's did (succeeded, aborted or canceled) with its error_code and
error_string. A goal refused here (bad trajectory, shaped duration over MoveIt's allowance
with ``over_duration: refuse``, controller not there or rejecting) is rejected and the reason
logged: an action's rejection carries no text. Needs control_msgs; without it the proxy is
not served and the node says why in one line.
"""

import threading
import time

from peis_ros.core.trajectory import TrajectoryError
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.task import Future

__all__ = ['make_proxy', 'TrajectoryProxy', 'allowed_duration_s']

# How often a goal's coroutine looks whether its shaping is done, s.
_POLL_S = 0.002

try:
    from action_msgs.msg import GoalStatus
    from control_msgs.action import FollowJointTrajectory
    _MISSING = None
except ImportError as error:  # control_msgs is not on PyPI: see docs/node.md
    _MISSING = str(error)


def allowed_duration_s(expected_s: float, scaling: float, margin_s: float) -> float:
    """Return MoveIt's execution allowance: ``expected * scaling + margin`` (s)."""
    return expected_s * scaling + margin_s


def make_proxy(channel):
    """Return the channel's TrajectoryProxy, or None with an error logged if it cannot run."""
    if _MISSING is not None:
        channel.node.get_logger().error(
            f'{channel.name}: the FollowJointTrajectory proxy is not served: control_msgs is '
            f'missing ({_MISSING}); the topics work without it')
        return None
    return TrajectoryProxy(channel)


class TrajectoryProxy:
    """The proxy action server and the client of the controller's action."""

    def __init__(self, channel):
        self.channel = channel
        node, values = channel.node, channel.values
        self.controller_action = values['controller_action']
        self.timeout_s = float(values['controller_timeout_s'])
        self.scaling = float(values['duration_scaling'])
        self.margin_s = float(values['duration_margin_s'])
        self.accept_over = values['over_duration'] == 'accept'
        self.group = ReentrantCallbackGroup()
        self._pending = {}   # id(goal request) -> (controller goal handle, generation)
        self._pending_lock = threading.Lock()
        self.goals = self.rejected = 0
        self.client = ActionClient(node, FollowJointTrajectory, self.controller_action,
                                   callback_group=self.group)
        self.server = ActionServer(
            node, FollowJointTrajectory, values['action_server'],
            execute_callback=self._execute, goal_callback=self._on_goal,
            cancel_callback=self._on_cancel, callback_group=self.group)
        self.name = node.resolve_topic_name(values['action_server'])

    def describe(self) -> str:
        """Return e.g. '/peis_shaper/follow_joint_trajectory -> /arm/follow... (3 goals)'."""
        return (f'{self.name} -> {self.controller_action} ({self.goals} goals, '
                f'{self.rejected} rejected)')

    def _reject(self, reason: str) -> GoalResponse:
        self.rejected += 1
        self.channel.node.get_logger().warn(f'{self.channel.name}: goal rejected: {reason}')
        return GoalResponse.REJECT

    async def _on_goal(self, goal):
        """Shape the goal and forward it; accept it if the controller accepts it."""
        channel = self.channel
        # Shaped in the channel's shaping thread; this coroutine waits without holding the
        # executor (the stream channels tick meanwhile).
        shaping = channel.submit(channel.prepare, goal.trajectory, channel.now_ns())
        while not shaping.done():
            await self._sleep(_POLL_S)
        try:
            prepared = shaping.result()
        except TrajectoryError as error:
            with channel.lock:
                channel.refuse('goal', error)
            return self._reject(str(error))
        allowed = allowed_duration_s(prepared.raw_duration_s, self.scaling, self.margin_s)
        if prepared.shaped_duration_s > allowed:
            over = (f'the shaped trajectory lasts {prepared.shaped_duration_s:.3f} s, more than '
                    f"MoveIt's allowance {prepared.raw_duration_s:.3f} s x {self.scaling:g} + "
                    f"{self.margin_s:g} s = {allowed:.3f} s (raise MoveIt's "
                    'allowed_execution_duration_scaling / allowed_goal_duration_margin, or '
                    'set over_duration: accept)')
            if not self.accept_over:
                return self._reject(over)
            channel.node.get_logger().warn(f'{channel.name}: goal accepted although {over}')
        if not await self._server_ready():
            return self._reject(f"the controller's action {self.controller_action} is not "
                                f'available (waited {self.timeout_s:g} s)')
        with channel.lock:
            prepared = channel.finish(prepared)
        forwarded = FollowJointTrajectory.Goal(
            trajectory=prepared.message, path_tolerance=goal.path_tolerance,
            component_path_tolerance=goal.component_path_tolerance,
            goal_tolerance=goal.goal_tolerance,
            component_goal_tolerance=goal.component_goal_tolerance,
            goal_time_tolerance=goal.goal_time_tolerance)
        handle = await self.client.send_goal_async(
            forwarded, feedback_callback=lambda feedback: self._on_feedback(goal, feedback))
        if not handle.accepted:
            return self._reject(f'the controller {self.controller_action} rejected the shaped '
                                'goal (its log says why)')
        with channel.lock:
            generation = channel.shaping.commit(prepared)
            channel.shaped += 1
        with self._pending_lock:
            self._pending[id(goal)] = [handle, generation, None]
        self.goals += 1
        return GoalResponse.ACCEPT

    async def _server_ready(self) -> bool:
        """Wait up to controller_timeout_s for the controller's server, not blocking the loop."""
        deadline = time.monotonic() + self.timeout_s
        while not self.client.server_is_ready():
            if time.monotonic() >= deadline:
                return False
            await self._sleep(0.05)
        return True

    async def _sleep(self, seconds: float) -> None:
        """Wait ``seconds``: a one-shot timer completes a future the coroutine awaits."""
        node = self.channel.node
        future = Future()

        def done():
            timer.cancel()
            if not future.done():
                future.set_result(None)
        timer = node.create_timer(seconds, done, callback_group=self.group)
        try:
            await future
        finally:
            node.destroy_timer(timer)

    def _on_feedback(self, goal, feedback) -> None:
        with self._pending_lock:
            entry = self._pending.get(id(goal))
        if entry is not None and entry[2] is not None:
            entry[2].publish_feedback(feedback.feedback)

    async def _on_cancel(self, goal_handle):
        with self._pending_lock:
            entry = self._pending.get(id(goal_handle.request))
        if entry is None:
            return CancelResponse.REJECT
        response = await entry[0].cancel_goal_async()
        return CancelResponse.ACCEPT if response.goals_canceling else CancelResponse.REJECT

    async def _execute(self, goal_handle):
        """Wait for the controller's result; end as it ended, with its result."""
        key = id(goal_handle.request)
        with self._pending_lock:
            entry = self._pending[key]
            entry[2] = goal_handle
        handle, generation = entry[0], entry[1]
        try:
            response = await handle.get_result_async()
        finally:
            with self._pending_lock:
                self._pending.pop(key, None)
        status, result = response.status, response.result
        if status == GoalStatus.STATUS_SUCCEEDED:
            goal_handle.succeed()
        else:
            # The controller stopped this trajectory: it holds, the next one starts afresh
            # (unless a newer goal has replaced it already).
            with self.channel.lock:
                self.channel.shaping.forget(generation)
            if status == GoalStatus.STATUS_CANCELED and goal_handle.is_cancel_requested:
                goal_handle.canceled()
            else:
                goal_handle.abort()
        return result
