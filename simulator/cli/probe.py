"""``python -m simulator probe``: spray a test panel and print the split, or sweep the bands.

The probe itself is :func:`simulator.concrete.probe.run_probe`; one probe prints its result as
one JSON object. ``--sweep`` runs :func:`simulator.concrete.probe.run_sweep` over the table of
:mod:`simulator.concrete.bands` and prints a row per setup, each marked in or outside its band,
then a JSON summary as the last line (``--json``: the whole sweep as one JSON object instead);
it exits 1 when any row is outside.
"""

from __future__ import annotations

import argparse
import json

from simulator.cli import CommandError
from simulator.concrete.model import MIXES, SpraySettings
from simulator.concrete.probe import run_probe, run_sweep
from simulator.environment.panel import ORIENTATIONS


def configure(parser: argparse.ArgumentParser) -> None:
    """The probe's setup; defaults are good technique with a wet mix on a wall."""
    defaults = SpraySettings()
    parser.add_argument("--sweep", action="store_true",
                        help="probe the whole table of bands and check every row (exit 1 if any is outside)")
    parser.add_argument("--json", action="store_true", help="with --sweep: print the sweep as one JSON object")
    parser.add_argument("--distance-m", type=float, default=1.5, help="nozzle distance, m (default 1.5)")
    parser.add_argument("--angle-deg", type=float, default=0.0, help="jet off perpendicular, degrees (default 0)")
    parser.add_argument("--orientation", choices=ORIENTATIONS, default="wall", help="panel: wall, overhead or floor")
    parser.add_argument("--target-mm", type=float, default=50.0, help="new layer to lay over the test panel, mm")
    parser.add_argument("--panel-m", type=float, default=0.6, help="edge of the test panel, m (default 0.6)")
    parser.add_argument("--volume-l", type=float, default=None,
                        help="hold the nozzle still at the panel's centre and spray this many litres instead")
    parser.add_argument("--mix", choices=MIXES, default=defaults.mix, help="wet or dry mix")
    parser.add_argument("--pump-m3h", type=float, default=defaults.pump_m3h, help="pump rate, m³/h")
    parser.add_argument("--air-bar", type=float, default=defaults.air_pressure_bar, help="nozzle air, bar")
    parser.add_argument("--accelerator-pct", type=float, default=defaults.accelerator_pct,
                        help="accelerator dosage, %% of cement")
    parser.add_argument("--half-angle-deg", type=float, default=defaults.half_angle_deg, help="jet half-angle, degrees")
    parser.add_argument("--layer-mm", type=float, default=0.0, help="existing concrete layer, mm (default 0: bare rock)")
    parser.add_argument("--rays", type=int, default=512, help="rays per step")
    parser.add_argument("--seed", type=int, default=0, help="jitter seed")


def _sweep(args: argparse.Namespace) -> int:
    result = run_sweep(seed=args.seed)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{'orientation':<9} {'mix':<3} {'dist m':>6} {'angle':>5} {'layer':>5}  {'rebound':>7} "
              f"{'overspray':>9} {'fall-out':>8}  {'band':<11}  verdict")
        for row in result["rows"]:
            lo, hi = row["band"]
            print(f"{row['orientation']:<9} {row['mix']:<3} {row['distance_m']:>6.1f} {row['angle_deg']:>5.0f} "
                  f"{row['layer_mm']:>5.0f}  {100 * row['rebound_ratio']:>6.1f}% {100 * row['overspray_ratio']:>8.1f}% "
                  f"{100 * row['fallout_ratio']:>7.1f}%  {100 * lo:>4.1f}-{100 * hi:<5.1f}%  "
                  f"{'in band' if row['ok'] else 'OUTSIDE: ' + '; '.join(row['failures'])}")
        print(json.dumps({"rows": result["rows_total"], "outside": result["outside"],
                          "seconds": round(result["seconds"], 1)}))
    return 1 if result["outside"] else 0


def run(args: argparse.Namespace) -> int:
    if args.sweep:
        return _sweep(args)
    if args.json:
        raise CommandError("--json goes with --sweep (a single probe always prints JSON)")
    try:
        settings = SpraySettings(mix=args.mix, pump_m3h=args.pump_m3h, air_pressure_bar=args.air_bar,
                                 accelerator_pct=args.accelerator_pct, half_angle_deg=args.half_angle_deg)
        result = run_probe(distance_m=args.distance_m, angle_deg=args.angle_deg, orientation=args.orientation,
                           settings=settings, layer_m=args.layer_mm / 1e3, target_m=args.target_mm / 1e3,
                           area_m=args.panel_m, volume_m3=None if args.volume_l is None else args.volume_l / 1e3,
                           rays=args.rays, seed=args.seed)
    except ValueError as error:
        raise CommandError(str(error)) from None
    print(json.dumps(result))
    return 0
