"""The spray kernel phase by phase: where a spraying step's time goes inside a replay of the bench's session.

Records the session of ``bench/replay.py`` (the ``practice`` scenario on the default ``drift``
tunnel, ten minutes of autopilot, judged by the course's rules) and replays its log on one
thread with copies of the spray kernel (:func:`~simulator.concrete.kernels.spray_step`, its
cone cast and its deposit) that read the processor's cycle counter between their phases. The
copies are the kernels' own source with a reading added before each line named in
:data:`STAMPS`, so they do the same arithmetic in the same order: the replay is checked to be
bit-identical to the live session. The counter is converted to time by timing it against the
clock; a reading costs a few nanoseconds, well under a microsecond of a step (bench/RESULTS.md).

Prints each phase's mean time per spraying step (us) and its share of the kernel, and as its
last line a JSON object: ``spray_steps``, ``kernel_us`` (the instrumented kernel's mean per
spraying step), ``phases`` (phase name: us, in the kernel's order; the cast's and the
deposit's parts follow them), ``counter_ghz`` and ``bit_identical``. ``--log`` replays a log
already recorded (its own live statistics are then not known, and nothing is compared).

    python bench/phases.py [--seconds 600] [--log LOG] [--repeat 1]
"""

from __future__ import annotations

import argparse
import inspect
import json
import re
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import cgutils, types
from numba.extending import intrinsic

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.replay import COURSE_RULES, bench_scenario  # noqa: E402
from simulator import operators  # noqa: E402
from simulator.concrete import kernels  # noqa: E402
from simulator.replay import compare_stats  # noqa: E402
from simulator.session import Session  # noqa: E402
from simulator.sessionlog import LogReader  # noqa: E402

# For each kernel copied: the lines before which the counter is read, and the phase that ends
# at each reading (None: the first reading, where the kernel's own count starts). A kernel
# whose source no longer holds one of these lines stops the bench with its name.
STAMPS = {
    "spray_step": [
        ("n = shares.shape[0]", None),
        ("axis, e1, e2 = basis[2], basis[0], basis[1]", "jet pattern"),
        ("for j in range(4):", "cone cast"),
        ("n_touched = shade_deposit(", "axis cast"),
        ("n_fell = _spray_layer(", "adhesion and deposit"),
        ("return n_touched, n_fell", "new layer and refresh"),
    ],
    "cast_cone": [
        ("stats = np.empty(4, dtype=np.int64)", None),
        ("stats[1] = n_clusters", "cast: culling segments, blocks, clusters"),
        ("stats[2] = n_in + n_straddle", "cast: projecting clusters, boxing triangles"),
        ("grid = min(max(int(grid_scale", "cast: triangle terms"),
        ("pairs = 0", "cast: sorting the rays into the grid"),
        ("# the triangles reaching behind", "cast: edge refusals and exact tests"),
        ("stats[3] = pairs + n_straddle", "cast: straddling triangles"),
        ("return stats", "cast: writing the hits in ray order"),
    ],
    "shade_deposit": [
        ("n = weights.shape[0]", None),
        ("# the totals, in ray order", "deposit: each ray's adhesion"),
        ("r2 = radius * radius", "deposit: totals"),
        ("n_slots, first_ray, n_gathered = _gather(", "deposit: set-up"),
        ("# each triangle's rays, in ray order, shared", "deposit: gathering candidates"),
        ("# then each candidate's concrete onto its vertex", "deposit: sharing rays over them"),
        ("if first_ray >= n:", "deposit: candidates onto vertices"),
    ],
}
# The phases of the whole step (the others are parts of the cast and the deposit).
STEP_PHASES = [phase for _, phase in STAMPS["spray_step"] if phase]


@intrinsic
def _cycles(typingctx):
    """The processor's cycle counter (LLVM's readcyclecounter: the TSC on x86)."""
    def codegen(context, builder, signature, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(64), []),
                                            "llvm.readcyclecounter")
        return builder.call(fn, [])
    return types.int64(), codegen


@njit
def _now():
    return _cycles()


def _counter_hz() -> float:
    """Counter ticks per second, against the clock over half a second."""
    _now()
    begin, start = _now(), time.perf_counter()
    time.sleep(0.5)
    return (_now() - begin) / (time.perf_counter() - start)


def _stamped_source(kernel, slots: dict[str, int], calls: dict[str, str]) -> str:
    """The source of ``kernel`` (a numba dispatcher) as a plain function taking ``ticks``
    first, adding the ticks since the last reading to ``ticks[slot]`` before each stamped line,
    and calling the stamped copies ``calls`` (name: copy) instead of the kernels named."""
    name = kernel.py_func.__name__
    source = textwrap.dedent(inspect.getsource(kernel.py_func))
    source = re.sub(r"^@njit\(.*\)\n", "", source, flags=re.MULTILINE)
    source = source.replace(f"def {name}(", f"def {name}_stamped(ticks, ", 1)
    lines = source.split("\n")
    for anchor, phase in STAMPS[name]:
        at = next((i for i, line in enumerate(lines) if anchor in line), None)
        if at is None:
            raise SystemExit(f"bench/phases.py: {name} no longer has the line {anchor!r}; update STAMPS")
        indent = lines[at][:len(lines[at]) - len(lines[at].lstrip())]
        if phase is None:
            stamp = f"{indent}_last = _cycles()"
        else:
            stamp = f"{indent}_read = _cycles(); ticks[{slots[phase]}] += _read - _last; _last = _read"
        lines.insert(at, stamp)
    source = "\n".join(lines)
    for callee, copy in calls.items():
        if f"{callee}(" not in source:
            raise SystemExit(f"bench/phases.py: {name} no longer calls {callee}; update the bench")
        source = re.sub(rf"\b{callee}\(", f"{copy}(ticks, ", source, count=1)
    return source


def stamped_spray_step(slots: dict[str, int]):
    """The stamped copy of the spray kernel, calling stamped copies of the cast and the deposit."""
    scope = dict(kernels.__dict__)
    scope["_cycles"] = _cycles
    scope["prange"] = range  # the serial kernels' loops
    for kernel, calls in ((kernels.cast_cone, {}), (kernels.shade_deposit, {}),
                          (kernels.spray_step, {"cast_cone": "cast_cone_stamped",
                                                "shade_deposit": "shade_deposit_stamped"})):
        name = kernel.py_func.__name__
        exec(compile(_stamped_source(kernel, slots, calls), f"<stamped {name}>", "exec"), scope)
        scope[f"{name}_stamped"] = njit(scope[f"{name}_stamped"])
    return scope["spray_step_stamped"]


def stamped_replay(log_path: Path, stamped, ticks: np.ndarray, spray_steps: int | None = None
                   ) -> tuple[dict, int, float]:
    """Replay the log on one thread with the stamped kernel (only until ``spray_steps``
    spraying steps, if given); (final statistics, spraying steps, seconds in the kernel)."""
    reader = LogReader(log_path)
    session = Session.from_log_header(reader.header, threads=1)
    calls, seconds = 0, 0.0

    def kernel(*args):
        nonlocal calls, seconds
        begin = time.perf_counter()
        result = stamped(ticks, *args)
        seconds += time.perf_counter() - begin
        calls += 1
        return result

    original = kernels.spray_step
    kernels.spray_step = kernel  # the engine calls the kernel through the module
    try:
        for controls in reader:
            session.step(controls)
            if spray_steps is not None and calls >= spray_steps:
                break
    finally:
        kernels.spray_step = original
    return session.snapshot(), calls, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0, help="simulated session length, s")
    parser.add_argument("--log", type=Path, help="replay this session log instead of recording the bench's")
    parser.add_argument("--repeat", type=int, default=1, help="replays; the phases are their mean")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")

    phases = [phase for stamps in STAMPS.values() for _, phase in stamps if phase]
    slots = {phase: i for i, phase in enumerate(phases)}
    stamped = stamped_spray_step(slots)
    hz = _counter_hz()
    ticks = np.zeros(len(phases), dtype=np.int64)
    with tempfile.TemporaryDirectory() as folder:
        live = None
        log_path = args.log
        if log_path is None:
            log_path = Path(folder) / "bench.soelog"
            session = Session(bench_scenario(seconds=args.seconds, requirements=COURSE_RULES), 0,
                              log_path=log_path, threads=1)
            operator = operators.create("autopilot")
            operator.reset(session)
            with session:
                while not session.ended:
                    session.step(operator.controls(session))
            live = session.snapshot()
        stamped_replay(log_path, stamped, np.zeros_like(ticks), spray_steps=1)  # compiles the copies, untimed
        identical, calls, seconds = True, 0, 0.0
        for _ in range(args.repeat):
            stats, replay_calls, replay_seconds = stamped_replay(log_path, stamped, ticks)
            calls += replay_calls
            seconds += replay_seconds
            if live is not None:
                differences = compare_stats(live, stats, rtol=0.0, atol=0.0)
                identical = identical and not differences
                if differences:
                    print("replay DIFFERS from the live session: " + "; ".join(map(str, differences)))

    us = {phase: 1e6 * ticks[slots[phase]] / hz / max(calls, 1) for phase in phases}
    kernel_us = 1e6 * seconds / max(calls, 1)
    step_total = sum(us[phase] for phase in STEP_PHASES)
    print(f"{calls // args.repeat:,} spraying steps a replay, {args.repeat} replay(s) on one thread; "
          f"the stamped kernel {kernel_us:.1f} us a call, numba's call included; counter {hz / 1e9:.3f} GHz")
    for phase in phases:  # the cast's and the deposit's parts indented under the whole step's phases
        indent = "    " if phase not in STEP_PHASES else "  "
        print(f"{indent}{phase:<48} {us[phase]:7.1f} us  {100 * us[phase] / step_total:5.1f} %")
    print(f"  {'the phases together':<48} {step_total:7.1f} us")
    if live is not None:
        print("replays bit-identical to the live session" if identical else "replays DIFFER")
    print(json.dumps({"spray_steps": calls // args.repeat, "kernel_us": round(kernel_us, 2),
                      "phases": {phase: round(us[phase], 2) for phase in phases},
                      "counter_ghz": round(hz / 1e9, 4), "bit_identical": identical if live is not None else None}))


if __name__ == "__main__":
    main()
