"""The results screen of a station session: its headline figures, and the files it leaves.

When a session ends the station shows the time, the concrete used, adhesion and waste, the
thickness reached, coverage and collisions, the score where the scenario has requirements and
why it ended, beside the thickness map; :func:`write_results` leaves ``results.json`` (the
statistics and the rules' verdict) and ``thickness_map.png`` in the session's folder. The map
shows the worked part of the tunnel (the assessed region and the concrete, with a margin:
:func:`~simulator.concrete.thickness_map.worked_area`), judged against the target only over
the assessed region, as the overlay is.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from simulator import metrics
from simulator.concrete.thickness_map import thickness_map_png, worked_area
from simulator.i18n import gettext as _
from simulator.render.scene import overlay_region
from simulator.rules import Evaluation


def write_results(session: Any, out: Path) -> dict[str, Any]:
    """End ``session`` if it still runs and write its results into the folder ``out`` (made if
    missing); what was written: ``stats``, ``evaluation`` (as a dict) and ``thickness_map`` (its path)."""
    evaluation = session.evaluation if session.ended else session.stop()
    stats = session.snapshot()
    out.mkdir(parents=True, exist_ok=True)
    judged = overlay_region(session)
    map_path = thickness_map_png(session.env, out / "thickness_map.png",
                                 session.scenario.target_thickness_mm / 1000.0,
                                 mask=worked_area(session.env, judged if judged.any() else None),
                                 assessed=judged)
    results = {"stats": stats, "evaluation": evaluation.to_dict(), "thickness_map": str(map_path)}
    (out / "results.json").write_text(json.dumps(results, indent=2, default=float), encoding="utf-8")
    return results


def results_lines(stats: dict[str, float], evaluation: Evaluation) -> list[str]:
    """The results screen's lines: the headline figures, the score where rules judge it, why it ended."""
    def value(metric, scale: float = 1.0, digits: int = 1) -> str:
        v = stats.get(metric.name)
        return "--" if v is None or v != v else f"{v * scale:.{digits}f}"

    lines = [
        _("time").ljust(16) + f"{value(metrics.TIME_S)} s",
        _("concrete used").ljust(16) + f"{value(metrics.SPRAYED_M3, 1.0, 3)} m³",
        _("adhesion").ljust(16) + f"{value(metrics.ADHESION_RATIO, 100, 0)} %",
        _("waste").ljust(16) + f"{value(metrics.WASTE_RATIO, 100, 0)} %",
        _("thickness mean").ljust(16) + f"{value(metrics.THICKNESS_MEAN_MM)} mm   "
        + _("min") + f" {value(metrics.THICKNESS_MIN_MM)} mm",
        _("coverage").ljust(16) + f"{value(metrics.COVERAGE_RATIO, 100, 0)} %",
        _("collisions").ljust(16) + value(metrics.COLLISIONS, 1.0, 0),
    ]
    if evaluation.requirements:
        lines.append(_("score").ljust(16) + f"{evaluation.score:.0f} / 100")
    if evaluation.reason:
        lines.append(_("ended: %(reason)s") % {"reason": reason_words(evaluation.reason)})
    return lines


_NO_LONGER = re.compile(r"^(?P<requirement>.+) can no longer be met \((?P<detail>.+)\)$")
_REACHED = re.compile(r"^(?P<condition>.+) reached$")


def reason_words(reason: str) -> str:
    """``simulator.rules``' reason for an end (its parts joined by "; ") in the active language;
    the rules themselves (``coverage_ratio >= 0.9``) stay as written, keys and all."""
    parts = []
    for part in reason.split("; "):
        if match := _NO_LONGER.match(part):
            parts.append(_("%(requirement)s can no longer be met (%(detail)s)") % match.groupdict())
        elif match := _REACHED.match(part):
            parts.append(_("%(condition)s reached") % match.groupdict())
        else:
            parts.append(_(part))  # a stop in words: "ended by the operator"
    return "; ".join(parts)


def results_screen(evaluation: dict[str, Any], lines: list[str]) -> tuple[str, tuple[str, ...]]:
    """The results screen's (title, lines): ``evaluation`` as :func:`write_results` keeps it
    (a dict), ``lines`` from :func:`results_lines`; the title says passed or not where rules judge."""
    verdict = ""
    if evaluation.get("requirements"):
        verdict = " — " + (_("passed") if evaluation.get("passed") else _("not passed"))
    return _("Results") + verdict, (*lines, _("press any key to close"))
