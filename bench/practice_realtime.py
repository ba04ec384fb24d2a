"""Real time in practice mode: simulated seconds per wall-clock second in a real window,
against the same loop capped at four steps a frame.

``python bench/practice_realtime.py [--size WxH] [--seconds S] [--repeat N]``

Runs practice mode (the ``practice`` scenario on the built-in ``drift``, the keyboard device,
spray held from 0.5 s) in a window for ``--seconds`` of simulated time, and times it from the
first frame that steps the session to the one that ends it. Needs a display: ``DISPLAY`` (an
Xvfb server is started when none is set and Xvfb is installed). In turn, ``--repeat`` times:

* **paced**: the loop as shipped, catching up to ``CATCH_UP_S`` of simulated time a frame;
* **capped**: the same loop allowed at most four steps a frame, the slowest frames' time
  given up (how the loop ran before it caught up).

Prints each run's simulated/wall ratio and frame rate, the medians and the load average; the
last line is a JSON object: paced_ratio_median, capped_ratio_median, paced_fps_median,
capped_fps_median, runs, size, seconds, load_average.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simulator.render.scene import load_environment  # noqa: E402
from simulator.scenario import load_scenario  # noqa: E402
from simulator.session import Session  # noqa: E402
from simulator.station.practice import FramePacer, KeyPress, PracticeApp, PracticeOptions  # noqa: E402

CAPPED_STEPS = 4  # the loop's old limit of steps per frame


class TimedPractice(PracticeApp):
    """Practice mode that notes when the session starts stepping and when it ends."""

    def __init__(self, *args, capped: bool, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.capped = capped
        self.first: float | None = None
        self.end: float | None = None
        self.sim_s = 0.0

    def make_pacer(self, session) -> FramePacer:
        if self.capped:
            return FramePacer(session.dt, CAPPED_STEPS)
        return super().make_pacer(session)

    def advance(self, frame_dt, **kwargs):
        if self.first is None:
            self.first = time.perf_counter()
        return super().advance(frame_dt, **kwargs)

    def _finish(self) -> None:
        self.end, self.sim_s = time.perf_counter(), self.session.time_s
        super()._finish()


def run_once(make_session, size: tuple[int, int], seconds: float, capped: bool, out: Path) -> dict:
    options = PracticeOptions(size=size, duration_s=seconds, results_s=0.0, out_dir=out,
                              presses=(KeyPress("space", 0.5, seconds),))
    app = TimedPractice(make_session, "keyboard", options, capped=capped)
    app.run()
    wall = app.end - app.first
    return {"ratio": app.sim_s / wall, "fps": options.frames / wall, "wall_s": wall, "sim_s": app.sim_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    xvfb = None
    if not os.environ.get("DISPLAY"):
        if shutil.which("Xvfb") is None:
            sys.exit("no DISPLAY and no Xvfb: run under a display or install xvfb")
        display = f":{90 + os.getpid() % 100}"
        xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", "1920x1080x24"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(1.0)
        os.environ["DISPLAY"] = display
    os.environ.setdefault("SDL_VIDEODRIVER", "x11")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    scenario = load_scenario("practice")
    environment = load_environment(scenario.environment)

    def make_session() -> Session:
        return Session(scenario, 0, environment=environment)

    runs: dict[str, list[dict]] = {"paced": [], "capped": []}
    out = Path(os.environ.get("TMPDIR", "/tmp")) / f"soe-bench-practice-{os.getpid()}"
    try:
        for i in range(args.repeat):
            for kind in ("paced", "capped"):
                result = run_once(make_session, size, args.seconds, kind == "capped", out)
                runs[kind].append(result)
                print(f"run {i + 1} {kind:6s}: {result['sim_s']:.1f} s simulated in {result['wall_s']:.1f} s "
                      f"wall ({result['ratio']:.2f}x real time) at {result['fps']:.1f} frames/s", flush=True)
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(timeout=10)
    load = os.getloadavg()
    figures = {f"{kind}_{name}_median": statistics.median(r[name] for r in runs[kind])
               for kind in ("paced", "capped") for name in ("ratio", "fps")}
    print(f"paced {figures['paced_ratio_median']:.2f}x real time, capped at {CAPPED_STEPS} steps a frame "
          f"{figures['capped_ratio_median']:.2f}x; frames/s {figures['paced_fps_median']:.1f} / "
          f"{figures['capped_fps_median']:.1f}; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(json.dumps({**figures, "runs": runs, "size": args.size, "seconds": args.seconds,
                      "load_average": list(load)}))


if __name__ == "__main__":
    main()
