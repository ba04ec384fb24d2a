"""``python -m simulator env``: build, inspect and list tunnel environments.

``env build --from procedural|import|scan|builtin ... --out FILE`` makes an Environment file
(plus a preview PNG beside it), showing a progress bar for every step and a summary at the end;
``env info FILE`` prints what a file holds; ``env list`` names the built-in environments;
``env add FILE`` keeps a file in the station's store (a build is not stored by itself).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from simulator.cli import CommandError

# The rock a procedural build adds beyond its profile line unless told otherwise, metres
# (the values of simulator.environment.procedural.tunnel).
DEFAULT_OVERBREAK = 0.15
DEFAULT_LOOKOUT = 0.1
# A procedural build larger than this is refused before it starts (a profile in the wrong
# units or a mistyped spacing would otherwise run for minutes and write hundreds of MB); the
# built-ins have under a million vertices.
MAX_BUILD_VERTICES = 10_000_000


def configure(parser: argparse.ArgumentParser) -> None:
    """The build, info, list and add subcommands."""
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)

    build = sub.add_parser("build", help="build an environment file",
                           description="Build an environment from a recipe, a mesh or a point cloud.")
    build.add_argument("--from", dest="source", required=True,
                       choices=("procedural", "import", "scan", "builtin"),
                       help="what to build from")
    build.add_argument("input", nargs="?",
                       help="mesh file (import), point cloud (scan) or built-in name (builtin)")
    build.add_argument("--out", required=True, help="environment file to write (.npz)")
    build.add_argument("--spacing", type=float, default=None,
                       help="vertex spacing, metres (default 0.05; built-ins: their own)")
    build.add_argument("--units", default="m", help="units of an imported file: m, cm, mm, ft, in")
    build.add_argument("--name", default=None, help="display name stored in the file")
    build.add_argument("--preview", default=None, help="preview PNG path (default: beside --out)")
    build.add_argument("--no-preview", action="store_true", help="do not render a preview")
    build.add_argument("--quiet", action="store_true", help="no progress bars")
    build.add_argument("--max-vertices", type=int, default=MAX_BUILD_VERTICES,
                       help=f"refuse a procedural build of more vertices (default {MAX_BUILD_VERTICES:,})")
    shape = build.add_argument_group("procedural")
    shape.add_argument("--profile", default="horseshoe",
                       help="horseshoe, d_shaped, circular, or a survey file of x, height points (m)")
    shape.add_argument("--design-line", action="store_true",
                       help="build the profile line as it is: no overbreak, no look-outs")
    shape.add_argument("--width", type=float, default=6.0, help="span (diameter if circular), m")
    shape.add_argument("--height", type=float, default=None, help="invert to crown, m (default 5; circular: full)")
    shape.add_argument("--arch-radius", type=float, default=None, help="D-shaped arch radius, m")
    shape.add_argument("--length", type=float, default=20.0, help="length to the face, m")
    shape.add_argument("--radius", type=float, default=None, help="curve radius, m (+ right, - left)")
    shape.add_argument("--open", action="store_true", help="no face: open at both ends")
    shape.add_argument("--overbreak", type=float, default=None,
                       help=f"overbreak depth, m (default {DEFAULT_OVERBREAK:g}; 0 = smooth)")
    shape.add_argument("--overbreak-scale", type=float, default=1.5, help="largest rock features, m")
    shape.add_argument("--round-length", type=float, default=4.0, help="blast round advance, m")
    shape.add_argument("--lookout", type=float, default=None,
                       help=f"look-out step per round, m (default {DEFAULT_LOOKOUT:g}; 0 = none)")
    shape.add_argument("--bolts", type=float, default=None, help="rock-bolt pattern spacing, m")
    shape.add_argument("--seed", type=int, default=0, help="roughness seed")
    mesh = build.add_argument_group("import")
    mesh.add_argument("--fill-holes", action="store_true", help="fill holes in an imported mesh")

    info = sub.add_parser("info", help="describe an environment file")
    info.add_argument("file", help="environment file (.npz)")
    info.add_argument("--json", action="store_true", help="print JSON instead of text")

    sub.add_parser("list", help="list the built-in environments")

    add = sub.add_parser("add", help="keep an environment file on this station, found by its content hash",
                         description="Check an environment file and keep it in the station's store, where "
                                     "a scenario naming its content hash finds it.")
    add.add_argument("file", help="environment file (.npz)")


class Progress:
    """A tqdm bar for each step of a build, closed when the next step starts."""

    LABELS = {"read": "read", "sample": "sample mesh", "check": "check points", "axis": "find axis",
              "unwrap": "unwrap", "filter": "filter noise", "fill": "fill holes",
              "triangulate": "triangulate", "generate": "generate", "environment": "segment",
              "save": "save", "preview": "preview"}

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.bar: Any = None
        self.step: str | None = None

    def __call__(self, step: str, done: float, total: float) -> None:
        if not self.enabled:
            return
        if step != self.step:
            self.close()
            from tqdm import tqdm

            whole = total > 1
            self.bar = tqdm(total=total if whole else None, desc=f"{self.LABELS.get(step, step):>12}",
                            unit=" points" if whole else "", unit_scale=whole, leave=True, file=sys.stderr,
                            disable=None,
                            bar_format=None if whole else "{desc}: {elapsed}")
            self.step = step
        if total > 1:
            self.bar.n = done
            self.bar.refresh()
        if done >= total:
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
            self.step = None


def _errors() -> tuple[type[Exception], ...]:
    from simulator.environment import builtin, importer, procedural, profiles, scan
    from simulator.environment.mesh import MeshError

    return (profiles.ProfileError, procedural.ProceduralError, scan.ScanError,
            importer.MeshImportError, builtin.BuiltinError, MeshError)


def _procedural(args: argparse.Namespace, spacing: float, facts: dict[str, Any]):
    from simulator.environment import procedural, profiles

    if args.profile in profiles.PROFILES:
        if args.profile == "circular":
            profile = profiles.circular(args.width, args.height)
        elif args.profile == "d_shaped":
            profile = profiles.d_shaped(args.width, 5.0 if args.height is None else args.height, args.arch_radius)
        else:
            profile = profiles.horseshoe(args.width, 5.0 if args.height is None else args.height)
    elif Path(args.profile).is_file():
        survey = profiles.load_survey(args.profile)
        profile = survey.profile
        facts["survey"] = survey
    else:
        raise CommandError(
            f"--profile {args.profile!r} is neither a profile name ({', '.join(profiles.PROFILES)}) nor a file"
        )
    overbreak, lookout = _rock(args, facts)
    estimate = procedural.vertex_count(profile, args.length, spacing, face=not args.open)
    if estimate > args.max_vertices:
        raise CommandError(
            f"a {profile.width:.3g} x {profile.height:.3g} m profile over {args.length:g} m at {spacing:g} m "
            f"spacing makes about {estimate:,} vertices, more than the limit of {args.max_vertices:,}; "
            "check the profile's units and the spacing (--max-vertices raises the limit)"
        )
    return procedural.tunnel(
        profile, length=args.length, spacing=spacing, radius=args.radius, face=not args.open,
        overbreak=overbreak, overbreak_scale=args.overbreak_scale,
        round_length=args.round_length, lookout=lookout, bolt_spacing=args.bolts,
        seed=args.seed, name=args.name,
    )


def _rock(args: argparse.Namespace, facts: dict[str, Any]) -> tuple[float, float]:
    """The overbreak and look-out of a procedural build, and the summary line saying so."""
    if args.design_line:
        given = [f"--{name} {value:g}" for name, value in (("overbreak", args.overbreak), ("lookout", args.lookout))
                 if value]
        if given:
            raise CommandError(f"--design-line builds the line as it is: it takes no {' or '.join(given)}")
        facts["rock"] = "none: the surface is the profile line (--design-line)"
        return 0.0, 0.0
    overbreak = DEFAULT_OVERBREAK if args.overbreak is None else args.overbreak
    lookout = DEFAULT_LOOKOUT if args.lookout is None else args.lookout
    defaults = [name for name, value in (("overbreak", args.overbreak), ("look-outs", args.lookout)) if value is None]
    line = (f"overbreak {overbreak:g} m, look-outs {lookout:g} m per {args.round_length:g} m round "
            "beyond the profile line")
    if defaults:
        line += f" ({' and '.join(defaults)} by default; --design-line for none)"
    facts["rock"] = line
    return overbreak, lookout


def _build_surface(args: argparse.Namespace, progress: Progress) -> tuple[Any, dict[str, Any]]:
    """The Surface for ``args`` and facts for the summary."""
    from simulator.environment import builtin, importer, scan

    spacing = 0.05 if args.spacing is None else args.spacing
    facts: dict[str, Any] = {}
    if args.source in ("import", "scan", "builtin") and not args.input:
        raise CommandError(f"--from {args.source} needs an input ({'a name' if args.source == 'builtin' else 'a file'})")
    if args.source == "procedural":
        progress("generate", 0, 1)
        surface = _procedural(args, spacing, facts)
        progress("generate", 1, 1)
        facts["source"] = f"procedural {surface.meta['recipe']['profile']}"
    elif args.source == "builtin":
        overrides = {} if args.spacing is None else {"spacing": args.spacing}
        progress("generate", 0, 1)
        surface = builtin.from_recipe(builtin.recipe(args.input, **overrides))
        progress("generate", 1, 1)
        facts["source"] = f"built-in {args.input}"
    elif args.source == "import":
        surface, report, mesh_report = importer.import_mesh(
            args.input, spacing=spacing, units=args.units, fill_holes=args.fill_holes,
            name=args.name, progress=progress)
        facts["source"] = f"import {Path(args.input).name} ({mesh_report.triangles_in:,} triangles)"
        facts["scan"] = report
    else:
        points = scan.open_points(args.input, units=args.units, progress=progress)
        surface, report = scan.reconstruct(points, spacing=spacing, name=args.name or Path(args.input).stem,
                                           progress=progress)
        surface.meta["recipe"] = {"builder": "scan", "file": Path(args.input).name, "units": args.units,
                                  "spacing": spacing}
        facts["source"] = f"scan {Path(args.input).name}"
        facts["scan"] = report
    return surface, facts


def _build(args: argparse.Namespace) -> int:
    from simulator.environment.mesh import Environment

    started = time.perf_counter()
    out = Path(args.out)
    if out.suffix != ".npz":
        out = out.with_name(out.name + ".npz")
    if not out.parent.is_dir():
        raise CommandError(f"--out: folder {out.parent} does not exist")
    progress = Progress(not args.quiet)
    try:
        surface, facts = _build_surface(args, progress)
        progress("environment", 0, 1)
        env = Environment.from_surface(surface)
        progress("environment", 1, 1)
    except _errors() as error:
        progress.close()
        raise CommandError(str(error)) from None
    progress("save", 0, 1)
    partial = out.with_name(f"{out.stem}.{os.getpid()}.part.npz")
    try:
        env.save(partial)
        os.replace(partial, out)
    except OSError as error:
        partial.unlink(missing_ok=True)
        raise CommandError(f"cannot write {out}: {error.strerror}") from None
    progress("save", 1, 1)
    preview_path = None
    if not args.no_preview:
        preview_path = Path(args.preview) if args.preview else out.with_suffix(".png")
        progress("preview", 0, 1)
        try:
            from simulator.render.gl import RenderError
            from simulator.render.preview import write_preview

            try:
                write_preview(env, preview_path, title=env.meta.get("name"))
            except RenderError as error:
                print(f"warning: no preview ({error})", file=sys.stderr)
                preview_path = None
        finally:
            progress("preview", 1, 1)
    _print_summary(env, facts, out, preview_path, time.perf_counter() - started)
    return 0


def _print_summary(env: Any, facts: dict[str, Any], out: Path, preview: Path | None, seconds: float) -> None:
    report = facts.get("scan")
    lines = [f"built {out} in {seconds:.1f} s", f"  source        {facts['source']}"]
    if "survey" in facts:
        lines += _survey_lines(facts["survey"])
    if "rock" in facts:
        lines.append(f"  rock          {facts['rock']}")
    if report is not None:
        dropped = report.points_noise + report.points_equipment + report.points_invalid
        lines += [
            f"  points in     {report.points_in:,}",
            f"  dropped       {dropped:,} as noise ({report.points_noise:,} stray, "
            f"{report.points_equipment:,} on equipment, {report.points_invalid:,} invalid); "
            f"{report.points_outside:,} beyond the rebuilt ends",
            f"  holes filled  {report.holes:,} ({report.holes_area_m2:.2f} m2)",
            f"  axis          {report.axis}"
            + (f", radius {report.radius_m:.0f} m" if report.radius_m else "")
            + (", face found" if report.face else ", open ends") + f", {report.length_m:.1f} m long",
        ]
    edges = env.edge_length
    lines += [
        f"  vertices      {env.n_vertices:,}",
        f"  triangles out {env.n_faces:,}",
        f"  spacing       mean {edges['mean']:.3f} m, max {edges['max']:.3f} m",
        f"  content hash  {env.content_hash}",
    ]
    if env.repairs:
        lines.append(f"  repairs       {'; '.join(env.repairs)}")
    if preview is not None:
        lines.append(f"  preview       {preview}")
    print("\n".join(lines))


def _count(count: int, noun: str) -> str:
    return f"{count:,} {noun}{'' if count == 1 else 's'}"


def _survey_lines(survey: Any) -> list[str]:
    """What a build made of a survey file: how it was read, what was dropped, any gap."""
    f, c = survey.file, survey.cleaning
    decimal = "decimal commas" if f.decimal == "comma" else "decimal points"
    names = ("x", "height")
    columns = ", ".join(f"{name} = column {column}" for name, column in zip(names, f.columns, strict=True))
    lines = [
        f"  survey        {f.path.name} (sha256 {f.sha256[:16]}), {f.encoding}, "
        f"{f.separator}-separated, {decimal}",
        f"  columns       {columns} of {f.column_count}" + (f" ({f.column_note})" if f.column_note else ""),
        f"  points read   {f.points_read:,}" + (f" ({_count(f.text_lines, 'header or comment line')} skipped)"
                                               if f.text_lines else ""),
    ]
    parts = [f"{count:,} {what}" for count, what in (
        (f.not_finite, "NaN or infinite"), (f.unreadable, "unreadable"),
        (c.far_strays, "far off the profile"), (c.strays, "stray shots")) if count]
    dropped = f"  dropped       {survey.points_dropped:,}"
    if parts:
        dropped += f": {', '.join(parts)}"
        if f.first_bad is not None:
            dropped += f" (first unusable line {f.first_bad[0]}: {f.first_bad[1]!r})"
    lines.append(dropped)
    if c.gap is not None:
        length, a, b, along_invert = c.gap
        if along_invert:
            lines.append(f"  open arch     no points along the invert for {length:.2f} m (x {min(a[0], b[0]):.2f} .. "
                         f"{max(a[0], b[0]):.2f} m): closed with a flat invert")
        else:
            lines.append(f"  gap           no points for {length:.2f} m between ({a[0]:.2f}, {a[1]:.2f}) and "
                         f"({b[0]:.2f}, {b[1]:.2f}) m: bridged with a straight line")
    profile = survey.profile
    lines.append(f"  profile       {profile.width:.2f} x {profile.height:.2f} m, {len(profile.points):,} points")
    return lines


def describe(env: Any) -> dict[str, Any]:
    """What ``env info`` prints, as a JSON-friendly dict."""
    from simulator.environment import regions

    lo, hi = env.bounds
    return {
        "name": env.meta.get("name"),
        "source": env.meta.get("source"),
        "recipe": env.meta.get("recipe"),
        "content_hash": env.content_hash,
        "vertices": env.n_vertices,
        "triangles": env.n_faces,
        "segments": env.n_segments,
        "spacing_m": env.edge_length,
        "area_m2": env.total_area,
        "bounds_m": {"min": lo.tolist(), "max": hi.tolist()},
        "regions": regions.region_summary(env.vertex_area, env.region_id, env.region_names, env.chainage),
        "repairs": env.repairs,
    }


def _info(args: argparse.Namespace) -> int:
    from simulator.environment.mesh import Environment, MeshError

    path = Path(args.file)
    if not path.is_file():
        raise CommandError(f"{path}: no such file")
    try:
        env = Environment.load(path)
    except MeshError as error:
        raise CommandError(str(error)) from None
    facts = describe(env)
    if args.json:
        print(json.dumps(facts, indent=2))
        return 0
    s = facts["spacing_m"]
    lo, hi = np.array(facts["bounds_m"]["min"]), np.array(facts["bounds_m"]["max"])
    lines = [
        f"{path}: {facts['name'] or 'unnamed'}",
        f"  source        {facts['source']}",
        f"  content hash  {facts['content_hash']}",
        f"  vertices      {facts['vertices']:,}",
        f"  triangles     {facts['triangles']:,}",
        f"  spacing       min {s['min']:.3f}  median {s['median']:.3f}  mean {s['mean']:.3f}  max {s['max']:.3f} m",
        f"  area          {facts['area_m2']:.1f} m2",
        f"  bounds        x {lo[0]:.2f} .. {hi[0]:.2f}  y {lo[1]:.2f} .. {hi[1]:.2f}  z {lo[2]:.2f} .. {hi[2]:.2f} m",
        "  regions",
    ]
    for row in facts["regions"]:
        extent = (f"chainage {row['chainage_from_m']:.1f} .. {row['chainage_to_m']:.1f} m"
                  if row["vertices"] else "empty")
        lines.append(f"    {row['region']:<12} {row['area_m2']:>9.1f} m2  {row['vertices']:>10,} vertices  {extent}")
    if facts["recipe"]:
        lines.append(f"  recipe        {json.dumps(facts['recipe'], sort_keys=True)}")
    print("\n".join(lines))
    return 0


def _list() -> int:
    from simulator.environment import builtin

    for name in builtin.names():
        state = "cached" if builtin.cache_path(name).is_file() else "built on first use"
        print(f"{name:<8} {builtin.RECIPES[name]['description']} ({state})")
    return 0


def _add(args: argparse.Namespace) -> int:
    from simulator import paths
    from simulator.environment import store
    from simulator.environment.mesh import MeshError

    try:
        content_hash = store.add(Path(args.file))
    except MeshError as error:
        raise CommandError(str(error)) from None
    except OSError as error:
        raise CommandError(f"cannot write the store {paths.store_dir()}: {error.strerror}") from None
    print(f"{args.file}: stored as environment {content_hash}")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.action == "build":
        return _build(args)
    if args.action == "info":
        return _info(args)
    if args.action == "add":
        return _add(args)
    return _list()
