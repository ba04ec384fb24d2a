"""Replay and verification: re-simulate a session log headless and check what it reproduces.

A session is a pure function of (scenario, seed, controls), so replaying its log
(:mod:`simulator.sessionlog`) gives the statistics the station computed, bit for bit on the
same build. :func:`replay_log` re-simulates a log and returns a :class:`ReplayResult` (the
session after the last step, the log's own end record, how the replay ran and how long it
took); :func:`verify` replays a log and compares the statistics a station reported, and the
log's own, with the replay's, returning a :class:`Verification` (every differing metric with
both values, and whether the log came from another build). A log with checkpoints can be
replayed in stretches side by side, each checked to end exactly in the state the next starts
from; any doubt sends the replay back to the start, so no verdict rests on a checkpoint that
a replay did not reach.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from simulator import __version__, metrics
from simulator.build import build_id
from simulator.session import Session
from simulator.sessionlog import BLOCK_STEPS, LogReader, log_checkpoints

# What a step that sprays costs a replay against one that does not, for cutting a log into
# stretches of equal work: the ratio of the two kinds of step measured in a replay
# (bench/replay.py; figures in bench/RESULTS.md).
SPRAY_STEP_COST = 9.0

# How close a replay must come to the statistics a station reported. The session is
# deterministic, so a replay on the same build is bit-identical; the tolerance absorbs only
# last-digit differences of float sums across machines. Counts must match exactly.
VERIFY_RTOL = 1e-9
VERIFY_ATOL = 1e-9


@dataclass(frozen=True)
class ReplayResult:
    """A replayed log.

    session     : the session after the last step replayed (its ``snapshot()`` is the replay's
                  statistics; after a replay in stretches its ``path`` starts at the last one)
    stats       : the replay's final statistics (``session.snapshot()``), keyed by metric
    header      : the log's header
    steps       : steps replayed
    complete    : the log's end record was there and agreed with it
    stopped     : why the recorded session stopped (its end record; None when incomplete)
    final_stats : the statistics the log's end record holds ({} when incomplete)
    problem     : why an incomplete log stops early, in words ("" when complete)
    stretches   : the (first, last) steps of each stretch replayed side by side; () for a
                  replay from the start
    stretch_problem : why a replay meant to run in stretches ran from the start ("" if none)
    wall_s      : how long the replay took, seconds
    path        : (k, 3) float64 nozzle positions, metres, over the whole replay (the start and
                  after every step; also after a replay in stretches)
    path_spraying : (k,) bool, whether concrete left the nozzle on the step ending at each point
    """

    session: Session
    stats: dict[str, float]
    header: dict[str, Any]
    steps: int
    complete: bool
    stopped: str | None
    final_stats: dict[str, float]
    problem: str
    stretches: tuple[tuple[int, int], ...]
    stretch_problem: str
    wall_s: float
    path: np.ndarray
    path_spraying: np.ndarray

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per second of replay."""
        return self.session.time_s / self.wall_s if self.wall_s > 0 else float("inf")


@dataclass(frozen=True)
class Difference:
    """A metric a replay does not reproduce: its key, the value reported (None: not reported,
    or not a number) and the replay's (None: the replay does not compute it), and why, in words."""

    key: str
    reported: Any
    replayed: float | None
    message: str

    def __str__(self) -> str:
        return f"{self.key}: {self.message}"


@dataclass(frozen=True)
class Verification:
    """A log replayed against the statistics a station reported.

    replay          : the :class:`ReplayResult`
    differences     : the reported metrics the replay does not reproduce
    log_differences : the metrics of the log's own end record the replay does not reproduce
    other_build     : a sentence when the log was recorded by another build of the simulation
                      (a difference may then come from changed code), else None
    exact           : every reported metric is reproduced bit for bit
    """

    replay: ReplayResult
    differences: tuple[Difference, ...]
    log_differences: tuple[Difference, ...]
    other_build: str | None
    exact: bool

    @property
    def verified(self) -> bool:
        """The replay reproduces the reported statistics and the log's own."""
        return not self.differences and not self.log_differences


def usable_cores() -> int:
    """The cores this process may run on (its affinity; a container's limit, where the
    machine's count is larger): the default number of stretches a replay runs side by side."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def replay_log(path: str | Path, *, environment: Any = None, progress: Callable[[int], None] | None = None,
               threads: int | None = None, workers: int = 1) -> ReplayResult:
    """Re-simulate the log at ``path`` headless.

    environment : the Environment for a scenario that names a content hash (None: built-in)
    progress    : optional callable(steps_done) called every block, for progress bars
    threads     : the concrete engine's threads (None: every core numba may use; the result
                  is the same for any count)
    workers     : processes to replay with. Above 1, and where the log holds checkpoints, the
                  log is cut at up to ``workers - 1`` of them into stretches of about equal
                  work (:data:`SPRAY_STEP_COST`), replayed side by side (each on one engine
                  thread): every stretch but the last starts where the one before it ends and
                  must end in exactly the state the log's checkpoint there holds, which the
                  next stretch started from, so the last one, replayed here, ends as a replay
                  from the start would. Where any does not, the log is replayed from the start
                  instead (``stretch_problem`` says why).
    Raises :class:`~simulator.sessionlog.LogError` for a damaged or altered log.
    """
    from simulator.concrete.engine import MAX_THREADS

    threads = MAX_THREADS if threads is None else threads
    start = time.perf_counter()
    problem = ""
    if workers > 1:
        checkpoints, spraying = log_checkpoints(path)
        cuts = _cuts(sorted(checkpoints), spraying, workers)
        if cuts:
            result = _replay_in_stretches(path, environment, progress, checkpoints, cuts)
            if not isinstance(result, str):
                session, reader, paths = result
                bounds = [0, *cuts, reader.steps]
                return _result(session, reader, tuple(zip(bounds[:-1], bounds[1:], strict=True)), "",
                               time.perf_counter() - start, paths)
            problem = result
    session, reader = _replay(path, environment, progress, threads, 0, None)
    return _result(session, reader, (), problem, time.perf_counter() - start)


def verify(path: str | Path, reported: Mapping[str, Any], *, rtol: float = VERIFY_RTOL,
           atol: float = VERIFY_ATOL, **replay_options: Any) -> Verification:
    """Replay the log at ``path`` (``replay_options`` as for :func:`replay_log`) and compare
    the ``reported`` statistics, and the log's own final ones, with the replay's."""
    replay = replay_log(path, **replay_options)
    own = compare_stats(replay.final_stats, replay.stats, rtol=rtol, atol=atol) if replay.complete else []
    differences = compare_stats(reported, replay.stats, rtol=rtol, atol=atol)
    exact = not differences and all(replay.stats.get(key) == value for key, value in reported.items())
    return Verification(replay, tuple(differences), tuple(own), other_build(replay.header), exact)


def compare_stats(expected: Mapping[str, Any], replayed: Mapping[str, float], *, rtol: float = VERIFY_RTOL,
                  atol: float = VERIFY_ATOL) -> list[Difference]:
    """Every metric of ``expected`` that ``replayed`` does not reproduce.

    A value matches when ``|replayed - expected| <= atol + rtol * |expected|`` (counts: exactly).
    Keys are statistics keys (``coverage_ratio@crown``); an unknown or missing key differs.
    """
    differences = []
    for key, want in expected.items():
        try:
            metric, _ = metrics.split_qualified(key)
        except KeyError:
            differences.append(Difference(key, want, replayed.get(key), "not a metric"))
            continue
        if key not in replayed:
            differences.append(Difference(key, want, None, "the replay does not compute it"))
            continue
        got = replayed[key]
        if not isinstance(want, (int, float)) or isinstance(want, bool):
            differences.append(Difference(key, want, got, f"reported value {want!r} is not a number"))
            continue
        close = got == want if metric.integer else abs(got - want) <= atol + rtol * abs(want)
        if not close:
            differences.append(Difference(key, want, got, f"reported {want!r}, replay gives {got!r} "
                                                          f"(difference {got - want:.3g} {metric.unit})"))
    return differences


def other_build(header: Mapping[str, Any]) -> str | None:
    """A sentence for the user when the log was recorded by another build of the simulation
    than this one (``software.build`` in its header, see :mod:`simulator.build`), where a
    difference may come from the changed code rather than from an altered log; None on this
    build."""
    software = header.get("software")
    software = software if isinstance(software, Mapping) else {}
    recorded, version = software.get("build"), software.get("simulator")
    if recorded == build_id():
        return None
    this = f"this is build {build_id()} ({__version__})"
    if recorded is None:
        return (f"the log does not say which build of the simulator recorded it (simulator {version}); "
                f"{this}, so a difference may come from changed code rather than from an altered log")
    return (f"the log was recorded by build {recorded} of the simulator ({version}), {this}: "
            "a difference may come from the changed code rather than from an altered log")


def _result(session: Session, reader: LogReader, stretches: tuple[tuple[int, int], ...], stretch_problem: str,
            wall_s: float, earlier: list[tuple[np.ndarray, np.ndarray]] = ()) -> ReplayResult:
    # Each stretch's path starts where the one before it ends: that point is kept once.
    parts = [*earlier, (session.path, session.path_spraying)]
    points = np.concatenate([part[0][1 if k else 0:] for k, part in enumerate(parts)])
    spraying = np.concatenate([part[1][1 if k else 0:] for k, part in enumerate(parts)])
    return ReplayResult(session=session, stats=session.snapshot(), header=reader.header, steps=reader.steps,
                        complete=reader.complete, stopped=reader.stopped, final_stats=dict(reader.final_stats),
                        problem=reader.problem, stretches=stretches, stretch_problem=stretch_problem,
                        wall_s=wall_s, path=points, path_spraying=spraying)


def _cuts(steps: list[int], spraying: np.ndarray, workers: int) -> list[int]:
    """Up to ``workers - 1`` of the checkpoints' ``steps``, rising, that cut the log into
    stretches of about equal cost: each the nearest to an equal share of the whole, a step
    that sprays costing ``SPRAY_STEP_COST`` times one that does not."""
    cost = np.concatenate([[0.0], np.cumsum(np.where(spraying, SPRAY_STEP_COST, 1.0))])
    total = len(spraying)
    cuts: list[int] = []
    for k in range(1, workers):
        inside = [step for step in steps if (cuts[-1] if cuts else 0) < step < total]
        if inside:
            cuts.append(min(inside, key=lambda step: abs(cost[step] - k * cost[-1] / workers)))
    return sorted(set(cuts))


def _replay(path: str | Path, environment: Any, progress: Any, threads: int, start: int,
            checkpoint: bytes | None, until: int | None = None) -> tuple[Session, LogReader]:
    """Replay the log's steps after ``start`` (from ``checkpoint``, the state there; from the
    set-up where None) up to step ``until`` (None: its end)."""
    reader = LogReader(path)
    if checkpoint is None:
        session = Session.from_log_header(reader.header, environment=environment, threads=threads)
    else:
        session = Session.from_checkpoint(reader.header, checkpoint, environment=environment, threads=threads)
    controls = reader.controls(start)
    for state in controls:
        session.step(state)
        if progress is not None and reader.steps % BLOCK_STEPS == 0:
            progress(reader.steps)
        if until is not None and reader.steps >= until:
            controls.close()
            return session, reader
    if reader.stopped is not None and not session.ended:
        session.stop(reader.stopped)
    return session, reader


def _replay_stretch(path: str | Path, environment: Any, start: int, checkpoint: bytes | None, until: int,
                    expected: bytes, connection: Any) -> None:
    """In a worker process: replay steps ``start`` to ``until`` and send whether the state
    reached is the log's checkpoint ``expected`` (a sentence where it is not), with the
    stretch's nozzle path and its spraying flags (None after a failure)."""
    points = spraying = None
    try:
        session, reader = _replay(path, environment, None, 1, start, checkpoint, until)
        if reader.steps != until:
            answer = f"the stretch from step {start} ended at step {reader.steps}, not {until}"
        elif session.checkpoint() != expected:
            answer = f"the replay from step {start} does not reach the log's checkpoint at step {until}"
        else:
            answer = ""
            points, spraying = session.path, session.path_spraying
    except Exception as error:  # noqa: BLE001 - any failure sends the verifier back to the start
        answer = f"the stretch from step {start} failed: {error}"
    connection.send((answer, points, spraying))
    connection.close()


def _replay_in_stretches(path: str | Path, environment: Any, progress: Any, checkpoints: dict[int, bytes],
                         cuts: list[int]) -> tuple[Session, LogReader, list[tuple[np.ndarray, np.ndarray]]] | str:
    """Replay the stretches between ``cuts`` side by side (see :func:`replay_log`); the
    session and reader of the last and the nozzle paths of those before it, or why the
    stretches could not be trusted."""
    import multiprocessing

    context = multiprocessing.get_context("fork")
    bounds = [0, *cuts]
    running = []
    for start, until in zip(bounds[:-1], bounds[1:], strict=True):
        receive, send = context.Pipe(duplex=False)
        worker = context.Process(target=_replay_stretch, daemon=True,
                                 args=(path, environment, start, checkpoints.get(start), until, checkpoints[until],
                                       send))
        worker.start()
        send.close()
        running.append((worker, receive))
    try:
        session, reader = _replay(path, environment, progress, 1, cuts[-1], checkpoints[cuts[-1]])
    except Exception as error:  # noqa: BLE001 - any failure sends the verifier back to the start
        session, reader, problem = None, None, f"the last stretch failed: {error}"
    else:
        problem = ""
    paths = []
    for worker, receive in running:
        try:
            answer, points, spraying = receive.recv()
        except EOFError:
            answer, points, spraying = "a stretch's process ended without an answer", None, None
        worker.join()
        problem = problem or answer
        paths.append((points, spraying))
    if problem or session is None:
        return problem
    return session, reader, paths
