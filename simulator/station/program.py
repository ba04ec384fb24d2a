"""The station program: wait for the LMS to launch an attempt here, run it, deliver its results.

:class:`StationProgram` keeps a :class:`~simulator.station.link.Link` to the server (its own
thread) and runs sessions in the calling (main) thread. Idle, it waits for ``attempt.launch``;
given one it answers, resolves the environment (a built-in name needs nothing; a content hash
is found in the station's store or downloaded from the server and taken in by
:func:`simulator.environment.store.add`, which checks the hash), validates the scenario, builds
the session (its log in ``DATA/sessions/<attempt>/``), says ``attempt.started`` and runs it at
its fixed step, paced by the wall clock times ``speed`` (0: as fast as the machine goes),
driven by the operator the device names. A launch it cannot run is answered ``attempt.failed``
with the reason, and the station is idle again. While it runs, a ``live`` frame goes out at
most every 0.1 s of wall time and each of the session's events as an ``event``; another
launch is answered ``busy``, the same launch again (sent after a reconnect) ``result``, and
``attempt.end`` stops the session with the server's reason; a launch of an attempt that has
ended here is answered ``wrong_state`` and never runs it twice.

In a window (not ``headless``, :mod:`simulator.station.window`) the same program shows the
idle screen while it waits, the launch's student and assignment while the session is built,
the session with the HUD (driven by the device, or by the operator the window shows) and the
results screen afterwards; closing the window stops the program as SIGTERM does.

At the end — an ending condition, the operator finishing, the device's end button, the
server's ``attempt.end`` or the program being stopped (SIGINT/SIGTERM, the window closed:
reason :data:`STOPPED_REASON`) — the results are
written into the outbox on disk *first*, then ``attempt.ended`` is sent, then a delivery is
started: nothing that is graded depends on the link being up.

Test failpoint: with ``SOE_STATION_FAILPOINT=before-upload`` in the environment the process
exits at once (``os._exit(70)``) right after a finished attempt's results are in the outbox,
before ``attempt.ended`` is sent or any upload is tried; the fault tests use it to check that
the next start delivers them.
"""

from __future__ import annotations

import logging
import math
import os
import queue
import shutil
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from simulator import __version__, metrics
from simulator.build import build_id
from simulator.controls.mapping import Mapping
from simulator.station import protocol, uploader
from simulator.station.link import Inbound, Link, LinkState
from simulator.station.outbox import Outbox, OutboxError

log = logging.getLogger("soe.station")

STOPPED_REASON = "the station program was stopped"
FAILPOINT_ENV = "SOE_STATION_FAILPOINT"
FAILPOINT_BEFORE_UPLOAD = "before-upload"
FAILPOINT_EXIT_STATUS = 70
LIVE_INTERVAL_S = 0.1  # wall time between live frames: 10 Hz is smooth on a monitor page
SERIES_INTERVAL_S = 0.5  # simulated time between the samples of the result's series
SERIES_METRICS = (metrics.ADHESION_RATIO, metrics.WASTE_RATIO, metrics.THICKNESS_MEAN_MM,
                  metrics.COVERAGE_RATIO, metrics.SPRAYED_M3)
HEADLESS_DEVICES = ("autopilot", "sloppy")  # operators: they need no window (the window shows them)
LAUNCH_CARD_S = 2.0  # the least wall time the window shows a launch's student and assignment
# the session's event kinds as the protocol names them; the others are not reported
EVENT_KINDS = {"collision": "collision", "fallout": "fall_out", "target_popped": "target_popped",
               "requirement_met": "requirement_met", "requirement_failed": "requirement_failed",
               "ended": "ended", "setting_changed": "adjusted", "near_rock": "warning",
               "sequence_error": "warning", "device_lost": "warning"}


@dataclass(frozen=True)
class StationConfig:
    """How the program runs: the server's websocket URL and HTTP origin, the key, the data
    folder (``outbox/``, ``sessions/``), the device (an operator name when headless; in the
    window also keyboard, gamepad or serial:PORT), the speed (simulated seconds per wall-clock
    second; 0: as fast as possible), the window's size (px) and the control device's mapping
    (None: the shipped one)."""

    ws_url: str
    origin: str
    key: str
    data_dir: Path
    device: str = "autopilot"
    headless: bool = True
    speed: float = 1.0
    window_size: tuple[int, int] = (1280, 720)
    mapping: Mapping | None = None


class LaunchFailed(RuntimeError):
    """An attempt that cannot be run here; the message is the reason sent to the server."""


def finite_stats(stats: dict[str, float], *, keep_none: bool) -> dict[str, float | None]:
    """``stats`` with NaN/inf as None (``keep_none``) or left out, at most MAX_STATS of them."""
    clean: dict[str, float | None] = {}
    for name, value in stats.items():
        if len(clean) >= protocol.MAX_STATS:
            break
        number = float(value) if value is not None else math.nan
        if math.isfinite(number):
            clean[name] = number
        elif keep_none:
            clean[name] = None
    return clean


class StationProgram:
    """The station program (module docstring); :meth:`run` until :meth:`request_stop`."""

    def __init__(self, config: StationConfig) -> None:
        self.config = config
        self.outbox = Outbox(config.data_dir / "outbox")
        self.link = Link(config.ws_url, config.origin, config.key, self.outbox,
                         capabilities=[config.device if config.device in protocol.CAPABILITIES else "serial",
                                       "headless" if config.headless else "window"],
                         station_version=__version__, build=build_id())
        self.link.on_state(self._log_state)
        self.station: dict[str, Any] | None = None  # as the last accepted hello named it
        self.window = None
        self._idle_wait_s = 0.2  # between two looks at the inbox while idle
        if not config.headless:
            from simulator.station.window import IDLE_FRAME_S, StationWindow

            self._idle_wait_s = IDLE_FRAME_S

            self.window = StationWindow("none" if config.device in HEADLESS_DEVICES else config.device,
                                        size=config.window_size, speed=config.speed,
                                        on_quit=self.request_stop, mapping=config.mapping)
        self._stop = threading.Event()
        self._running: dict[str, Any] | None = None  # the launch payload of the attempt running
        self._ended: set[int] = set()  # attempts this run finished

    def request_stop(self) -> None:
        """Stop (from a signal handler or another thread): a running session ends with
        :data:`STOPPED_REASON` and its results go to the outbox."""
        self._stop.set()

    def _log_state(self, state: LinkState) -> None:
        if state.station:
            self.station = state.station
        log.info("link: %s", state.describe())

    # --- the program ----------------------------------------------------------------------------
    def run(self) -> int:
        """Run until stopped; the exit status (0). With a window it opens first (PracticeError
        when it or the device cannot be had, before anything is connected)."""
        if self.window is not None:
            try:
                self.window.open()
            except BaseException:
                self.window.close()
                raise
        previous = {}
        if threading.current_thread() is threading.main_thread():
            for number in (signal.SIGINT, signal.SIGTERM):
                previous[number] = signal.signal(number, lambda *_: self.request_stop())
        pending = self.outbox.attempts()
        log.info("station %s (build %s) for %s; %d result(s) waiting in the outbox", __version__,
                 build_id(), self.config.origin, len(pending))
        self.link.start()
        try:
            log.info("idle: waiting for an attempt")
            while not self._stop.is_set():
                if self.window is not None:
                    self.window.idle(self.link.state, self.station, self.config.origin)
                try:
                    inbound = self.link.inbox.get(timeout=self._idle_wait_s)
                except queue.Empty:
                    continue
                if inbound.message.type == "attempt.launch" and self._finished(inbound):
                    continue
                if inbound.message.type == "attempt.launch":
                    self._attempt(inbound)
                    if not self._stop.is_set():
                        log.info("idle: waiting for an attempt")
                else:
                    self._answer_idle(inbound)
        finally:
            if self.window is not None:
                self.window.close()
            self.link.stop(flush_s=2.0)
            for number, handler in previous.items():
                signal.signal(number, handler)
        log.info("station stopped")
        return 0

    def _finished(self, inbound: Inbound) -> bool:
        """Refuse a launch of an attempt that already ended here (a launch sent again after a
        reconnect can arrive after its session ended): running it twice would make a second,
        different result for the same attempt."""
        attempt = inbound.message.payload.get("attempt")
        if attempt not in self._ended and attempt not in self.outbox.attempts():
            return False
        self.link.reply(inbound, "error", {"code": protocol.WRONG_STATE,
                                           "detail": f"attempt {attempt} has ended on this station; "
                                                     "its results are delivered or in the outbox"})
        return True

    def _answer_idle(self, inbound: Inbound) -> None:
        """A server call while no attempt runs (attempt.end)."""
        attempt = inbound.message.payload.get("attempt")
        if attempt in self._ended or attempt in self.outbox.attempts():
            self.link.reply(inbound, "result", {})  # it has ended already: nothing to stop
        else:
            self.link.reply(inbound, "error", {"code": protocol.UNKNOWN_ATTEMPT,
                                               "detail": f"attempt {attempt} is not running on this station"})

    def _answer_running(self, inbound: Inbound, attempt: int) -> str | None:
        """A server call while ``attempt`` runs; the reason to stop it, if the call says so."""
        message = inbound.message
        other = message.payload.get("attempt")
        if message.type == "attempt.launch":
            if other == attempt:  # sent again after a reconnect: it runs
                self.link.reply(inbound, "result", {})
            else:
                self.link.reply(inbound, "error", {"code": protocol.BUSY,
                                                   "detail": f"attempt {attempt} is running on this station"})
            return None
        if message.type == "attempt.end" and other == attempt:
            self.link.reply(inbound, "result", {})
            return message.payload["reason"]
        self._answer_idle(inbound)
        return None

    # --- one attempt ----------------------------------------------------------------------------
    def _attempt(self, inbound: Inbound) -> None:
        launch = inbound.message.payload
        attempt = launch["attempt"]
        self.link.reply(inbound, "result", {})
        log.info("attempt %d launched: %s, %s", attempt, launch["student"], launch["assignment"])
        self.link.running = attempt
        shown_until = time.monotonic() + LAUNCH_CARD_S
        if self.window is not None:
            self.window.card(str(launch["student"]), [(str(launch["assignment"]), "text"), ("", "dim"),
                                                      ("getting the session ready…", "dim")])
        try:
            try:
                session = self._prepare(launch)
            except LaunchFailed as error:
                reason = str(error)[:protocol.MAX_TEXT_CHARS]
                log.error("attempt %d cannot run: %s", attempt, reason)
                self.link.call("attempt.failed", {"attempt": attempt, "reason": reason})
                if self.window is not None:
                    self.window.card("This attempt cannot run here", [(reason, "bad")],
                                     until=time.monotonic() + LAUNCH_CARD_S * 2)
                return
            if self.window is not None:
                self.window.card(str(launch["student"]), [(str(launch["assignment"]), "text"), ("", "dim"),
                                                          ("starting", "good")], until=shown_until)
            self.link.call("attempt.started", {"attempt": attempt})
            log.info("attempt %d started", attempt)
            stopped, series = self._run_session(session, attempt)
            map_path = self._finish(session, launch, stopped, series)
        finally:
            self.link.running = None
        if self.window is not None and not self._stop.is_set():
            self.window.results_screen({"stats": session.snapshot(), "evaluation": session.evaluation.to_dict(),
                                 "thickness_map": str(map_path)},
                                interrupt=lambda: not self.link.inbox.empty())

    def _prepare(self, launch: dict[str, Any]) -> Any:
        """The session of ``launch``; LaunchFailed with the reason when it cannot be built."""
        from simulator.scenario import ScenarioError, validate_scenario
        from simulator.session import Session, SessionError

        attempt = launch["attempt"]
        try:
            scenario = validate_scenario(launch["scenario"])
        except ScenarioError as error:
            raise LaunchFailed(f"the scenario is not valid: {error}") from None
        environment = self._environment(scenario, launch["environment"]) if scenario.environment_is_hash else None
        folder = self.config.data_dir / "sessions" / str(attempt)
        shutil.rmtree(folder, ignore_errors=True)  # a run of this attempt a crash cut short
        try:
            folder.mkdir(parents=True)
            return Session(scenario, launch["seed"], environment=environment, log_path=folder / "session.soelog")
        except (ScenarioError, SessionError) as error:
            raise LaunchFailed(f"the session cannot be built: {error}") from None
        except OSError as error:
            raise LaunchFailed(f"cannot write the session log in {folder}: {error.strerror}") from None

    def _environment(self, scenario: Any, reference: dict[str, Any]) -> Any:
        """The Environment with the scenario's content hash: from the store, or downloaded."""
        from simulator.environment import store
        from simulator.environment.mesh import MeshError

        wanted = scenario.environment
        if reference["ref"] != wanted:
            raise LaunchFailed(f"the launch names environment {reference['ref']} but its scenario {wanted}")
        try:
            found = store.find(wanted)
        except MeshError as error:
            log.warning("the stored environment %s is damaged (%s): fetching it again", wanted, error)
            found = None
        if found is not None:
            return found
        if not reference.get("url"):
            raise LaunchFailed(f"environment {wanted} is not on this station and the server sent no URL for it")
        folder = self.config.data_dir / "environments"
        folder.mkdir(parents=True, exist_ok=True)
        target = folder / f".download-{wanted}.npz"
        log.info("downloading environment %s", wanted)
        try:
            uploader.download(reference["url"], self.config.origin, self.config.key, target,
                              max_bytes=reference.get("bytes") or 2**31)
            got = store.add(target)
        except uploader.DownloadError as error:
            raise LaunchFailed(f"environment {wanted} could not be downloaded: {error}") from None
        except MeshError as error:
            raise LaunchFailed(f"the downloaded environment {wanted} is unusable: {error}") from None
        except OSError as error:
            raise LaunchFailed(f"the downloaded environment could not be stored: {error}") from None
        finally:
            target.unlink(missing_ok=True)
        if got != wanted:
            raise LaunchFailed(f"the downloaded environment is {got}, not {wanted}")
        return store.find(wanted)

    def _run_session(self, session: Any, attempt: int) -> tuple[str | None, dict[str, list]]:
        """Run ``session`` to its end, in the window or headless; the outside reason it was
        stopped for (or None) and the series of headline statistics."""
        from simulator import operators

        series: dict[str, list] = {"time_s": [], **{m.name: [] for m in SERIES_METRICS}}
        operator = None
        if self.config.device in HEADLESS_DEVICES:
            try:
                operator = operators.create(self.config.device)
                operator.reset(session)
            except operators.OperatorError as error:
                session.stop(f"the operator cannot work on this scenario: {error}")
                self._report_end(session, attempt)
                return None, series

        def controls() -> Any:
            """The operator's controls for the next step; None (and the session stopped) when
            it has finished."""
            chosen = operator.controls(session)
            if chosen is None:
                session.stop(operators.OPERATOR_FINISHED)
                self._report_end(session, attempt)
            return chosen

        reporter = _Reporter(self, session, attempt, series)
        if self.window is not None:
            stopped = self.window.run_session(session, controls=None if operator is None else controls,
                                          step=reporter.step, poll=lambda: self._poll(attempt))
        else:
            stopped = self._run_headless(session, attempt, controls, reporter.step)
        if stopped is not None:
            session.stop(stopped)
            self._report_end(session, attempt)
        if reporter.result is not None:
            self._live(session, attempt, reporter.result)  # the final state, for the watchers
        return stopped, series

    def _run_headless(self, session: Any, attempt: int, controls, step) -> str | None:
        """Step ``session`` at its fixed step paced by the wall clock times the speed until it
        ends; the reason :meth:`_poll` gave to stop it, if it did."""
        speed = self.config.speed
        started = time.monotonic()
        while not session.ended:
            stopped = self._poll(attempt)
            if stopped is not None:
                return stopped
            now = time.monotonic()
            if speed > 0 and session.time_s >= (now - started) * speed + session.dt:
                time.sleep(min(0.02, (session.time_s - (now - started) * speed) / speed))
                continue
            chosen = controls()
            if chosen is None:
                break
            step(chosen)
        return None

    def _poll(self, attempt: int) -> str | None:
        """Answer what the server sent; the reason to stop, if it (or the program) says so."""
        while True:
            try:
                inbound = self.link.inbox.get_nowait()
            except queue.Empty:
                break
            reason = self._answer_running(inbound, attempt)
            if reason is not None:
                return reason
        return STOPPED_REASON if self._stop.is_set() else None

    def _report_end(self, session: Any, attempt: int) -> None:
        """The "ended" event of a session stopped from outside (stop() returns no events)."""
        self._event(attempt, "ended", session.time_s, session.evaluation.reason)

    def _event(self, attempt: int, kind: str, time_s: float, message: str) -> None:
        name = EVENT_KINDS.get(kind)
        if name is not None:
            self.link.send("event", {"attempt": attempt, "time_s": time_s, "kind": name,
                                     "message": message[:protocol.MAX_TEXT_CHARS]})

    def _sample(self, session: Any, series: dict[str, list]) -> None:
        stats = session.stats()
        series["time_s"].append(round(session.time_s, 6))
        for metric in SERIES_METRICS:
            value = stats.get(metric.name)
            series[metric.name].append(value if value is not None and math.isfinite(value) else None)

    def _live(self, session: Any, attempt: int, result: Any) -> None:
        limit = session.scenario.time_limit_s
        requirements = []
        for requirement in session.evaluation.requirements[:protocol.MAX_REQUIREMENTS]:
            value = requirement.value
            requirements.append({"state": requirement.state.value,
                                 "value": value if value is not None and math.isfinite(value) else None})
        self.link.live({
            "attempt": attempt, "time_s": session.time_s,
            "time_left_s": None if limit is None else max(0.0, limit - session.time_s),
            "stats": finite_stats(session.live_stats(), keep_none=True), "requirements": requirements,
            "nozzle": {"position": [float(v) for v in result.nozzle], "direction": [float(v) for v in result.jet_dir]},
            "spraying": bool(result.split.sprayed_m3 > 0),
        })

    def _finish(self, session: Any, launch: dict[str, Any], stopped: str | None, series: dict[str, list]) -> Path:
        """Results into the outbox, then attempt.ended, then a delivery (module docstring); the
        thickness map's path (in the session's folder)."""
        from simulator.concrete.thickness_map import thickness_map_png

        attempt = launch["attempt"]
        session.close()
        folder = self.config.data_dir / "sessions" / str(attempt)
        evaluation = session.evaluation
        reason = (evaluation.reason or "ended")[:protocol.MAX_TEXT_CHARS]
        log.info("attempt %d ended after %.1f s: %s", attempt, session.time_s, reason)
        field_path = folder / "field.npz"
        np.savez_compressed(field_path, thickness=session.env.thickness,
                            environment_hash=np.array(session.env.content_hash))
        map_path = thickness_map_png(session.env, folder / "thickness_map.png",
                                     session.scenario.target_thickness_m, mask=session.assessed)
        document = {"attempt": attempt, "stats": finite_stats(session.snapshot(), keep_none=False),
                    "series": series, "reason": reason, "stopped": stopped,
                    "station_version": __version__, "build": build_id()}
        try:
            item = self.outbox.add(attempt, launch["upload_url"], document,
                                   {"log": folder / "session.soelog", "field": field_path, "map": map_path})
            log.info("results of attempt %d are in the outbox (%s)", attempt, item.path.name)
        except OutboxError as error:
            log.error("the results of attempt %d could not go into the outbox: %s; they stay in %s",
                      attempt, error, folder)
        if os.environ.get(FAILPOINT_ENV) == FAILPOINT_BEFORE_UPLOAD:
            os._exit(FAILPOINT_EXIT_STATUS)
        self._ended.add(attempt)
        self.link.call("attempt.ended", {"attempt": attempt, "reason": reason, "stopped": stopped})
        self.link.deliver_soon()
        return Path(map_path)


class _Reporter:
    """One step of a running attempt and what the LMS hears of it: its events, the series'
    samples every SERIES_INTERVAL_S of session time, a live frame every LIVE_INTERVAL_S of wall
    time. The same for the window and headless."""

    def __init__(self, program: StationProgram, session: Any, attempt: int, series: dict[str, list]) -> None:
        self.program, self.session, self.attempt, self.series = program, session, attempt, series
        self.next_live = 0.0
        self.next_sample = SERIES_INTERVAL_S
        self.result: Any = None

    def step(self, controls: Any) -> Any:
        """Run one step with ``controls``; its StepResult."""
        program, session, attempt = self.program, self.session, self.attempt
        result = self.result = session.step(controls)
        for event in result.events:
            program._event(attempt, event.kind, event.time_s, event.message)
        if session.time_s >= self.next_sample - 1e-9:
            self.next_sample += SERIES_INTERVAL_S
            program._sample(session, self.series)
        now = time.monotonic()
        if now >= self.next_live:
            self.next_live = now + LIVE_INTERVAL_S
            program._live(session, attempt, result)
        return result
