"""Verification: the server replays a finished attempt's session log and checks it.

An attempt counts only when its replay, on the server, reproduces what its station reported
(DESIGN §8). :func:`attempt_verify` checks that the log is of the scenario and seed the attempt
ran, replays it headless (:func:`simulator.replay.verify`, with the environment by content
hash from the server's store), compares the station's final statistics and its thickness field
with the replay's, renders the thickness map from the stored field, and records a
:class:`~assignments.models.Verification`: verified (the attempt counts) or rejected, with
every metric that differed (station value, replay value). A log recorded by another build of
the simulator is replayed by the server's own build; its verdict says so.

Running it again on an attempt already verified or rejected changes nothing.
"""

from __future__ import annotations

import io
import logging
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from django.core.files.base import ContentFile
from django.db import transaction
from django.utils.translation import gettext_noop

from assignments.models import Attempt, AttemptStatus, Result, Verification
from assignments.services import attempt_verification_record
from lms.jobs.services import job_enqueue
from simulator.build import build_id
from simulator.scenario import ScenarioError, validate_scenario

log = logging.getLogger(__name__)

# The nozzle path kept for the report's plot: enough points to draw every pass of a long
# session, few enough to keep the record small.
PATH_POINTS_KEPT = 2000
# Differences listed on a rejected attempt's page and report; more only make it unreadable.
DIFFERENCES_KEPT = 50

# Stored in English; the pages translate it where they show it (the catalogue holds it).
NO_SESSION_LOG = gettext_noop("No session log was uploaded: there is nothing to replay.")
REJECTED_NOTE = gettext_noop("Could not be verified: its replay on the server did not reproduce what the station reported.")


class VerificationUnavailable(Exception):
    """The replay cannot run now for a reason that may pass (the environment is missing from the
    server's store, a file is unreadable): the job tries again later; nothing is recorded."""


def _checked_log(attempt: Attempt, scenario: Any, path: Path) -> str:
    """Why the log at ``path`` is not this attempt's session of ``scenario`` (its version's) ("" when it is)."""
    from simulator.sessionlog import LogError, LogReader

    try:
        header = LogReader(path).header
    except LogError as error:
        return f"The session log is damaged or was altered: {error}"
    try:
        recorded = validate_scenario(header.get("scenario")).to_dict()
    except (ScenarioError, TypeError) as error:
        return f"The session log's scenario is not valid: {error}"
    if recorded != scenario.to_dict():
        return (f"The session log is of another scenario than version {attempt.version.number} "
                f"of “{attempt.version.assignment.title}”, which this attempt ran.")
    if header.get("seed") != attempt.seed:
        return f"The session log ran seed {header.get('seed')!r}, not the attempt's seed {attempt.seed}."
    return ""


def _environment(scenario: Any) -> Any:
    if not scenario.environment_is_hash:
        return None
    from simulator.environment import store

    environment = store.find(scenario.environment)
    if environment is None:
        raise VerificationUnavailable(f"the environment {scenario.environment[:12]}… of this attempt is not "
                                      "in the server's environment store")
    return environment


def _stored_field(result: Result, shape: tuple[int, ...]) -> tuple[np.ndarray | None, str]:
    """The thickness field the station uploaded, and why it cannot be used ("" when it can)."""
    if not result.thickness_field:
        return None, "no thickness field was uploaded"
    try:
        with result.thickness_field.open("rb") as handle, np.load(io.BytesIO(handle.read()),
                                                                   allow_pickle=False) as data:
            thickness = np.asarray(data["thickness"], dtype=np.float64)
    except (OSError, ValueError, KeyError) as error:
        return None, f"the uploaded thickness field does not read: {error}"
    if thickness.shape != shape:
        return None, f"the uploaded thickness field has {thickness.shape[0]} vertices, the environment {shape[0]}"
    return thickness, ""


def _path_plot(points: np.ndarray, spraying: np.ndarray) -> dict[str, list]:
    """The nozzle path from above (x, y in metres), thinned to PATH_POINTS_KEPT points."""
    if len(points) == 0:
        return {}
    keep = np.unique(np.linspace(0, len(points) - 1, min(len(points), PATH_POINTS_KEPT)).astype(int))
    return {"x": [round(float(v), 3) for v in points[keep, 0]],
            "y": [round(float(v), 3) for v in points[keep, 1]],
            "spraying": [bool(v) for v in spraying[keep]]}


def _map_png(session: Any, thickness: np.ndarray | None) -> bytes | None:
    """The thickness map of the stored field (the replay's where the field is unusable)."""
    from simulator.concrete.thickness_map import thickness_map_png

    env = session.env
    if thickness is not None:
        env.thickness[:] = thickness
    with tempfile.TemporaryDirectory(prefix="soe-map-") as folder:
        try:
            path = thickness_map_png(env, Path(folder) / "map.png", session.scenario.target_thickness_m,
                                     mask=session.assessed)
        except ValueError as error:
            log.warning("no thickness map for the report: %s", error)
            return None
        return path.read_bytes()


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def attempt_verify(*, attempt_id: int, progress: Callable[[float, str], None] | None = None,
                   workers: int | None = None) -> Verification | None:
    """Replay the session log of finished attempt ``attempt_id`` and record the verdict.

    progress : optional callable(fraction 0..1, words) while the replay runs
    workers  : processes the replay may use (None: every usable core)
    Returns the attempt's Verification (the stored one, unchanged, when it was verified or
    rejected before; None for an attempt that has not finished). Raises
    VerificationUnavailable when the replay cannot run now.
    """
    from simulator.replay import usable_cores, verify
    from simulator.sessionlog import LogError

    attempt = Attempt.objects.select_related("version__assignment", "result").get(pk=attempt_id)
    result = getattr(attempt, "result", None)
    if result is None or attempt.status not in (AttemptStatus.FINISHED, AttemptStatus.VERIFIED,
                                                AttemptStatus.REJECTED):
        return None
    existing = Verification.objects.filter(result=result).first()
    if existing is not None or attempt.status != AttemptStatus.FINISHED:
        return existing
    record = Verification(result=result, replay_build=build_id(), log_build=result.build)
    scenario = attempt.version.to_scenario()
    problem = "" if result.session_log else NO_SESSION_LOG
    with tempfile.TemporaryDirectory(prefix="soe-verify-") as folder:
        path = Path(folder) / "session.soelog"
        if not problem:
            try:
                with result.session_log.open("rb") as source:
                    path.write_bytes(source.read())
            except OSError as error:
                raise VerificationUnavailable(f"the stored session log does not read: {error}") from None
            problem = _checked_log(attempt, scenario, path)
        mapped = None
        if not problem:
            environment = _environment(scenario)
            total = max(1, round(result.stats.get("time_s", 0.0) * scenario.step_hz))

            def replayed(steps: int) -> None:
                if progress is not None:
                    progress(min(0.99, steps / total), f"replaying step {steps:,} of about {total:,}")

            try:
                verification = verify(path, result.stats, environment=environment, progress=replayed,
                                      workers=workers or usable_cores())
            except LogError as error:
                problem = f"The session log is damaged or was altered: {error}"
            else:
                replay = verification.replay
                differences = [{"key": d.key, "station": _number(d.reported), "replay": d.replayed,
                                "message": d.message} for d in verification.differences]
                differences += [{"key": d.key, "station": _number(d.reported), "replay": d.replayed,
                                 "message": "the log's own end record: " + d.message}
                                for d in verification.log_differences]
                thickness, field_problem = _stored_field(result, replay.session.env.thickness.shape)
                if thickness is not None:
                    unequal = ~np.isclose(thickness, replay.session.env.thickness, rtol=1e-9, atol=1e-12)
                    if unequal.any():
                        differences.append({
                            "key": "thickness_field", "station": None, "replay": None,
                            "message": f"the uploaded thickness field differs from the replay's at "
                                       f"{int(unequal.sum()):,} of {unequal.size:,} vertices"})
                elif field_problem and result.thickness_field:
                    differences.append({"key": "thickness_field", "station": None, "replay": None,
                                        "message": field_problem})
                record.steps, record.session_s = replay.steps, replay.session.time_s
                record.replay_s, record.stretches = replay.wall_s, len(replay.stretches)
                record.other_build = verification.other_build or ""
                record.nozzle_path = _path_plot(replay.path, replay.path_spraying)
                record.differences = differences[:DIFFERENCES_KEPT]
                if differences:
                    names = ", ".join(dict.fromkeys(d["key"] for d in differences[:5]))
                    more = f" and {len(differences) - 5} more" if len(differences) > 5 else ""
                    problem = (f"The replay does not reproduce what the station reported: {names}{more}."
                               + (f" Note: {record.other_build}." if record.other_build else ""))
                mapped = (replay.session, thickness)
    record.verified = not problem
    record.summary = problem or (
        f"The server replayed the {record.steps:,} steps ({record.session_s:.0f} s) of the session log "
        f"in {record.replay_s:.1f} s and reproduced every statistic the station reported"
        + (" and its thickness field" if result.thickness_field else "") + "."
        + (f" The log was recorded by another build: {record.other_build}." if record.other_build else ""))
    with transaction.atomic():
        attempt = Attempt.objects.select_for_update().get(pk=attempt.pk)
        if attempt.status != AttemptStatus.FINISHED:  # another run got here first
            return Verification.objects.filter(result=result).first()
        record.save()
        attempt_verification_record(attempt=attempt, verified=record.verified,
                                    note="" if record.verified else REJECTED_NOTE)
        # In the same transaction as the verdict: a worker that dies now loses neither. (A
        # verified attempt also queues its student's course check: lms.certification.receivers.)
        job_enqueue(kind="attempt.report", subject=f"attempt:{attempt.pk}", again=True)
    log.info("attempt %d %s: %s", attempt.pk, "verified" if record.verified else "rejected", record.summary)
    if mapped is not None:
        # After the verdict: drawing the map takes about as long as a minute of replay, and
        # nobody waits for it but the report, queued again to show it.
        map_png = _map_png(*mapped)
        if map_png is not None:
            record.thickness_map.save(f"attempt-{attempt.pk}.png", ContentFile(map_png), save=False)
            record.save(update_fields=["thickness_map"])
            job_enqueue(kind="attempt.report", subject=f"attempt:{attempt.pk}", again=True)
    return record
