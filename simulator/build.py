"""Which build of the simulation a session ran on: a fingerprint of its code and its robot models.

A session is a pure function of its scenario, seed and controls on one build of the
simulation. A change to a kernel, to the adhesion model or to a robot's URDF changes the
results, while ``simulator.__version__`` moves only with releases. So every session log records
this fingerprint (``software.build`` in its header), and a replay on another build says so: a
difference it finds there may come from the changed code rather than from an altered log.

The fingerprint covers every Python source of the package and the robot models; the scenario
and the environment are in the log header already (the environment by its content hash).
"""

from __future__ import annotations

import functools
from pathlib import Path

from simulator.compiled_cache import sources_hash

# What the fingerprint covers, as glob patterns under the package folder.
BUILD_FILES = ("**/*.py", "robot/models/*.urdf", "robot/models/*.toml")
PACKAGE = Path(__file__).resolve().parent


def fingerprint(root: Path) -> str:
    """A hash of the files under ``root`` that :data:`BUILD_FILES` names (their paths and
    contents), 16 hex digits."""
    return sources_hash(root, BUILD_FILES)


@functools.cache
def build_id() -> str:
    """This build's fingerprint (of the installed package; computed once a process)."""
    return fingerprint(PACKAGE)
