"""
The node processes' life: a quiet exit on any number of SIGINT and SIGTERM.

A terminal's Ctrl-C under ``ros2 launch`` reaches a node twice (directly, and again as the
SIGINT launch forwards), and a supervisor may add a SIGTERM; any of them can come while the
node is still importing its modules, starting, spinning or already shutting down. Python's
default handler raises KeyboardInterrupt wherever the main thread happens to be (inside an
import, inside ``destroy_node`` joining the design worker), which prints a traceback and
makes the process die of the signal (launch: ``process has died [exit code -2]``).

So this module, which imports only the standard library, takes SIGINT and SIGTERM first
(each executable's ``main``, :mod:`peis_ros.node.shaper_main` and
:mod:`peis_ros.node.identifier_main`, calls :func:`take_signals` before it imports rclpy):

- before ROS is initialized there is nothing to close: a signal ends the process with exit
  code 0 at once (``os._exit``: no half-done import is unwound into a traceback);
- once ``rclpy.init`` has run, rclpy's own handler (installed on top of this one, which it
  calls afterwards) shuts the context down, which ends the spin; the node then closes its
  design worker and parameter thread and ``main`` returns 0. This handler does nothing more
  then, so a second or third signal during that shutdown is absorbed instead of raising in
  the middle of it;
- this handler notes every signal once ROS has started (:func:`signals_received`): where
  :func:`peis_ros.node.spinning.add_node_signals_held` takes rclpy's handlers out for a while
  (the events executor's first pass registers the node's entities), a signal rclpy did not act
  on is raised again afterwards, whether it came while they were out or just before (rclpy's
  thread, which ends with them, may not have acted on it yet).
"""

import os
import signal

__all__ = ['take_signals', 'ros_started', 'signals_taken', 'signals_received',
           'ignore_signals_to_the_end', 'STOP_SIGNALS']

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# received: the signal numbers seen since ros_started, each once, in order.
_state = {'ros_started': False, 'installed': False, 'received': {}}


def _on_signal(signum, frame) -> None:
    if not _state['ros_started']:
        os._exit(0)
    _state['received'][signum] = None
    # rclpy's handler, when installed, has already asked its thread to shut the context down;
    # the node ends from there.


def take_signals() -> None:
    """Handle SIGINT and SIGTERM as the module docstring says (idempotent, main thread)."""
    if _state['installed']:
        return
    for signum in STOP_SIGNALS:
        signal.signal(signum, _on_signal)
    _state['installed'] = True


def ros_started() -> None:
    """Say that rclpy.init has run: from now on a signal is rclpy's to act on."""
    _state['ros_started'] = True


def signals_taken() -> bool:
    """Return True when this module's handler is Python's for SIGINT and SIGTERM."""
    return all(signal.getsignal(signum) is _on_signal for signum in STOP_SIGNALS)


def signals_received() -> list:
    """Return the signal numbers this handler has seen since ros_started, each once."""
    return list(_state['received'])


def ignore_signals_to_the_end() -> None:
    """
    Ignore SIGINT and SIGTERM from now on: the executable's main has returned its exit code.

    The interpreter's finalization (3.12) puts the default disposition back for every signal
    with a Python handler: a SIGINT or SIGTERM then would end the process with -2 or -15 (the
    second Ctrl-C of a terminal under ``ros2 launch`` often lands there). An ignored signal is
    left ignored.
    """
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
