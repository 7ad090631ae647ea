"""
Shaper designs in a separate process, so that the node's samples never wait for one.

A live retune is checked by designing the new shaper (its cost: docs/benchmarks.md). In a
thread of the node's process that work would still hold the GIL the samples need (missed
ticks at 1 kHz, docs/benchmarks.md); in a process of its own it holds nothing of theirs.
:class:`DesignWorker` keeps one worker process, started by :meth:`DesignWorker.start` (the
node calls it at start-up) in the background by multiprocessing's ``spawn`` (the node's
process has DDS threads, which ``fork`` would not carry over). It is sent a ShaperConfig and
sends back the designed ImpulseTrain, or the ConfigError saying why there is none.
Discretizing is cheap and stays with the caller. The worker imports the configuration layer
(:mod:`peis_ros.config.schema`, :mod:`peis_ros.config.plan`) and the core only: no ROS module.

The worker runs at the lowest CPU priority (SCHED_IDLE, else nice 19) from before its imports
on (:mod:`peis_ros.node.worker_start`), with one BLAS thread; it ignores SIGINT and SIGTERM (a
signal to the node's process group is the node's to handle; the node ends the worker when it
ends) and is killed by the kernel if the node dies. If the
worker cannot be used (it died, it cannot start) or is starved (on a machine whose every core
is busy an idle-priority process gets no CPU at all, or a trickle of it: since the request,
it has had less than ``STARVED_CPU_SHARE`` of a CPU, checked every ``STARVED_AFTER_S``),
:meth:`DesignWorker.design` returns None and the caller designs in its own process, at the
node's priority: a retune then costs the samples what a design costs, but it is never refused
because the machine is busy. Until the requests so left are done, the worker is behind and the
next ones go to the caller at once.
"""

from collections import OrderedDict
import concurrent.futures
import contextlib
import multiprocessing
import os
import signal
import threading
import time
from typing import List, Optional, Union

from peis_ros.config.plan import build_shaper, design_train, realize, rescaled_design
from peis_ros.config.plan import ShaperConfig, ShaperDesign
from peis_ros.config.schema import ConfigError
from peis_ros.core.impulse_train import ImpulseTrain
from peis_ros.node.compat import pool_processes, shut_down_pool
from peis_ros.node.worker_start import LEFT_TO_THE_NODE, start_worker

__all__ = ['DesignWorker', 'DesignCache', 'DESIGN_TIMEOUT_S', 'DESIGN_CACHE_SIZE',
           'STARVED_AFTER_S', 'STARVED_CPU_SHARE']

# Longest a design may take in the worker before the change is refused.
DESIGN_TIMEOUT_S = 30.0
# A design waited for this long (s) while the worker had less than this share of one CPU
# since the request (checked again as long as it waits) is done by the caller instead: the
# worker is starved (SCHED_IDLE on a machine with no idle CPU), not slow; a worker designing
# has the whole share of a core. Counted since the request, not per window: a worker given
# a trickle just above a per-window bound passes every window, and at that share a design
# of a few seconds of CPU runs past the timeout.
STARVED_AFTER_S = 0.5
STARVED_CPU_SHARE = 0.25
# Shaper designs (and refusals) a DesignCache keeps, for retunes back to earlier values.
DESIGN_CACHE_SIZE = 32
_SINGLE_THREADED = dict.fromkeys(('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'),
                                 '1')


def _ready() -> bool:
    return True


def _design(config: ShaperConfig, sample_period: Optional[float] = None):
    """Design ``config`` in the worker; return the train as plain data (or raise ConfigError)."""
    train = design_train(config, sample_period)
    return (train.times.copy(), train.amplitudes.copy(), train.factors, train.name,
            dict(train.design))


class DesignWorker:
    """
    One worker process designing shapers on request.

    :meth:`start` starts it in the background; without that call the first :meth:`design`
    starts it. A worker lost (it died, a design timed out) is replaced at the next request.
    """

    def __init__(self, timeout_s: float = DESIGN_TIMEOUT_S,
                 starved_after_s: float = STARVED_AFTER_S):
        self._timeout_s = timeout_s
        self._starved_after_s = starved_after_s
        self._pool: Optional[concurrent.futures.ProcessPoolExecutor] = None
        self._lock = threading.Lock()
        self._closed = False
        # Designs sent to the worker (possible or not), times the worker was lost, and designs
        # left to the caller because the worker was starved.
        self.designs = 0
        self.failures = 0
        self.starved = 0
        # The requests left to the caller while the worker was starved, until they are done:
        # while one is, the worker is behind and new requests go to the caller at once (the
        # worker's queue never grows with a busy machine's retunes).
        self._abandoned: List[concurrent.futures.Future] = []

    def start(self) -> None:
        """Start the worker process now, in the background, instead of at the first design."""
        with self._lock:
            if self._closed or self._pool is not None:
                return
            try:
                self._pool = self._new_pool()
                with self._worker_environment():
                    self._pool.submit(_ready)
            except (OSError, RuntimeError, concurrent.futures.BrokenExecutor):
                self._discard()

    @staticmethod
    def _new_pool() -> concurrent.futures.ProcessPoolExecutor:
        return concurrent.futures.ProcessPoolExecutor(
            max_workers=1, mp_context=multiprocessing.get_context('spawn'),
            initializer=start_worker)

    @staticmethod
    @contextlib.contextmanager
    def _worker_environment():
        """
        Start workers with one BLAS thread and SIGINT/SIGTERM blocked.

        One BLAS thread: idle BLAS threads spin, at normal priority. The signals: a Ctrl-C
        reaches the whole process group, and a worker still starting (a second or so of
        imports before its initializer ignores them) would die of it with a traceback; the
        mask is inherited through the exec, so they wait until the initializer drops them.
        """
        saved = {name: os.environ.get(name) for name in _SINGLE_THREADED}
        os.environ.update(_SINGLE_THREADED)
        masked = hasattr(signal, 'pthread_sigmask')
        if masked:
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, LEFT_TO_THE_NODE)
        try:
            yield
        finally:
            if masked:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            for name, value in saved.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value

    def design(self, config: ShaperConfig,
               sample_period: Optional[float] = None) -> Optional[ImpulseTrain]:
        """
        Return the train ``config`` describes, designed in the worker; None if it cannot be.

        ``sample_period`` (s): the rate the train will run at (:func:`design_train`).

        Raises
        ------
        ConfigError
            When the design is impossible (the core's reason), took longer than the timeout,
            or the worker was closed (the node is shutting down).

        """
        with self._lock:
            if self._closed:
                raise ConfigError('the node is shutting down')
            self._abandoned = [f for f in self._abandoned if not f.done()]
            if self._abandoned:
                self.starved += 1
                return None
            try:
                if self._pool is None:
                    self._pool = self._new_pool()
                with self._worker_environment():
                    future = self._pool.submit(_design, config, sample_period)
            except (OSError, RuntimeError, concurrent.futures.BrokenExecutor):
                self._discard()
                return None
        self.designs += 1
        try:
            answer = self._answer(future)
            if answer is None:
                with self._lock:
                    self.starved += 1
                    self._abandoned.append(future)
                return None
            times, amplitudes, factors, name, design = answer
        except ConfigError:
            raise
        except concurrent.futures.TimeoutError:
            with self._lock:
                self._discard()
            raise ConfigError(f'the design took longer than {self._timeout_s:g} s') from None
        except Exception:  # a dead worker (BrokenProcessPool), an unpicklable answer...
            with self._lock:
                if self._closed:
                    raise ConfigError('the node is shutting down') from None
                self._discard()
            return None
        return ImpulseTrain(times, amplitudes, factors=factors, name=name, design=design)

    def _answer(self, future: concurrent.futures.Future):
        """
        Return the worker's answer to ``future``; None if the worker is starved.

        Raises what the design raised, or concurrent.futures.TimeoutError after the timeout.
        Starved: at a multiple of ``starved_after_s`` the worker process has had less than
        ``STARVED_CPU_SHARE`` of a CPU since the request was sent (its CPU time from /proc;
        where that cannot be read, the plain timeout). The request is left to finish in the
        worker unread (the worker stays, for the next request): not cancelled, because a
        cancelled request still queued when the worker is ended makes the pool's manager
        thread raise InvalidStateError (CPython 3.11's ``terminate_broken`` sets an exception
        on every queued future).
        """
        start = time.monotonic()
        cpu_start = self._worker_cpu_s()
        while True:
            left = self._timeout_s - (time.monotonic() - start)
            if left <= 0:
                raise concurrent.futures.TimeoutError
            try:
                return future.result(min(left, self._starved_after_s))
            except concurrent.futures.TimeoutError:
                pass
            now, cpu_now = time.monotonic(), self._worker_cpu_s()
            if (cpu_start is not None and cpu_now is not None
                    and cpu_now - cpu_start < STARVED_CPU_SHARE * (now - start)):
                return None

    def _worker_cpu_s(self) -> Optional[float]:
        """Return the CPU time (s) the worker process has used; None if it cannot be read."""
        pool = self._pool
        processes = pool_processes(pool) if pool is not None else []
        if len(processes) != 1:
            return None
        try:
            with open(f'/proc/{processes[0].pid}/stat', 'rb') as stat:
                fields = stat.read().rsplit(b')', 1)[1].split()
            # utime and stime: fields 14 and 15 of proc(5), 12 and 13 after the command.
            return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
        except (OSError, ValueError, IndexError, TypeError):
            return None

    def _discard(self) -> None:
        """Drop the pool (the next request starts a new worker)."""
        self.failures += 1
        self._abandoned = []
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        """
        End the worker at once, a design in progress with it; later requests raise ConfigError.

        The worker is killed (it ignores SIGINT and SIGTERM): waiting for a design to finish
        could hold the node's shutdown for seconds.
        """
        with self._lock:
            self._closed = True
            pool, self._pool = self._pool, None
        if pool is None:
            return
        processes = pool_processes(pool)
        # Killed before the pool shuts down: a worker still starting (reading its start-up
        # data) would otherwise find the pool's semaphores gone and print a traceback.
        for process in processes:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                process.kill()
        shut_down_pool(pool, 1.0)
        for process in processes:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                process.join(1.0)


class DesignCache:
    """
    The designs of the configurations asked for, the most recent ``size`` kept.

    Refusals are cached too (a design that fails takes the longest). ``enabled`` does not
    change the design, so switching the bypass never designs anything. Designs run in
    ``worker`` when there is one (and it can), else in the caller's process.

    With ``rescale``, a configuration that differs from one designed before by omega_n alone
    is not designed but rescaled from it where that is exact
    (:func:`peis_ros.config.plan.rescaled_design`; ``rescaled`` counts them): always from a
    design that was designed (or :meth:`add`-ed), so that rescales never pile up rounding.
    """

    def __init__(self, sample_period: float, worker: Optional[DesignWorker] = None,
                 size: int = DESIGN_CACHE_SIZE, rescale: bool = False):
        self.sample_period = sample_period
        self.worker = worker
        self.size = size
        self.rescale = rescale
        self.rescaled = 0
        self._designs: 'OrderedDict[ShaperConfig, Union[ShaperDesign, str]]' = OrderedDict()
        # rescale: the latest design designed of each configuration but its omega_n.
        self._sources: 'OrderedDict[ShaperConfig, ShaperDesign]' = OrderedDict()

    def __len__(self) -> int:
        """Return the number of designs (and refusals) kept."""
        return len(self._designs)

    def add(self, design: ShaperDesign) -> None:
        """Keep ``design`` (designed elsewhere: the node's at start-up) as if designed here."""
        key = design.config._replace(enabled=True)
        self._keep(key, design._replace(config=key))
        self._keep_source(key, design._replace(config=key))

    def design(self, config: ShaperConfig) -> ShaperDesign:
        """Return the design of ``config`` at the sample period; raise ConfigError why not."""
        key = config._replace(enabled=True)
        cached = self._designs.get(key)
        if cached is None:
            try:
                cached = self._rescaled(key)
                if cached is None:
                    cached = self._build(key)
                    self._keep_source(key, cached)
                else:
                    self.rescaled += 1
            except ConfigError as error:
                cached = str(error)
            self._keep(key, cached)
        else:
            self._designs.move_to_end(key)
        if isinstance(cached, str):
            raise ConfigError(cached)
        return cached._replace(config=config)

    def _keep(self, key: ShaperConfig, cached: Union[ShaperDesign, str]) -> None:
        self._designs[key] = cached
        self._designs.move_to_end(key)
        while len(self._designs) > self.size:
            self._designs.popitem(last=False)

    def _keep_source(self, key: ShaperConfig, design: ShaperDesign) -> None:
        if not self.rescale:
            return
        family = key._replace(omega_n=0.0)
        self._sources[family] = design
        self._sources.move_to_end(family)
        while len(self._sources) > self.size:
            self._sources.popitem(last=False)

    def _rescaled(self, key: ShaperConfig) -> Optional[ShaperDesign]:
        if not self.rescale:
            return None
        source = self._sources.get(key._replace(omega_n=0.0))
        if source is None:
            return None
        return rescaled_design(source, key, self.sample_period)

    def _build(self, config: ShaperConfig) -> ShaperDesign:
        if self.worker is not None:
            train = self.worker.design(config, self.sample_period)
            if train is not None:
                return realize(config, train, self.sample_period)
        return build_shaper(config, self.sample_period)
