"""``python -m simulator probe``: spray a test panel from a fixed nozzle and print the split.

The probe itself is :func:`simulator.concrete.probe.run_probe`; this prints its result as one
JSON object.
"""

from __future__ import annotations

import argparse
import json

from simulator.cli import CommandError
from simulator.concrete.model import MIXES, SpraySettings
from simulator.concrete.probe import run_probe
from simulator.environment.panel import ORIENTATIONS


def configure(parser: argparse.ArgumentParser) -> None:
    """The probe's setup; defaults are good technique with a wet mix on a wall."""
    defaults = SpraySettings()
    parser.add_argument("--volume-l", type=float, default=5.0, help="concrete to spray, litres (default 5)")
    parser.add_argument("--distance-m", type=float, default=1.5, help="nozzle distance, m (default 1.5)")
    parser.add_argument("--angle-deg", type=float, default=0.0, help="jet off perpendicular, degrees (default 0)")
    parser.add_argument("--orientation", choices=ORIENTATIONS, default="wall", help="panel: wall or overhead")
    parser.add_argument("--mix", choices=MIXES, default=defaults.mix, help="wet or dry mix")
    parser.add_argument("--pump-m3h", type=float, default=defaults.pump_m3h, help="pump rate, m³/h")
    parser.add_argument("--air-bar", type=float, default=defaults.air_pressure_bar, help="nozzle air, bar")
    parser.add_argument("--accelerator-pct", type=float, default=defaults.accelerator_pct,
                        help="accelerator dosage, %% of cement")
    parser.add_argument("--half-angle-deg", type=float, default=defaults.half_angle_deg, help="jet half-angle, degrees")
    parser.add_argument("--layer-mm", type=float, default=0.0, help="existing concrete layer, mm (default 0: bare rock)")
    parser.add_argument("--rays", type=int, default=1024, help="rays per step")
    parser.add_argument("--seed", type=int, default=0, help="jitter seed")


def run(args: argparse.Namespace) -> int:
    try:
        settings = SpraySettings(mix=args.mix, pump_m3h=args.pump_m3h, air_pressure_bar=args.air_bar,
                                 accelerator_pct=args.accelerator_pct, half_angle_deg=args.half_angle_deg)
        result = run_probe(volume_m3=args.volume_l / 1e3, distance_m=args.distance_m,
                           angle_deg=args.angle_deg, orientation=args.orientation, settings=settings,
                           layer_m=args.layer_mm / 1e3, rays=args.rays, seed=args.seed)
    except ValueError as error:
        raise CommandError(str(error)) from None
    print(json.dumps(result))
    return 0
