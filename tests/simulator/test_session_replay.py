"""Session logs replay to the same statistics; `replay --verify` catches altered logs and stats."""

import json
import struct

import numpy as np
import pytest

from simulator import metrics, operators
from simulator.build import build_id
from simulator.cli import main
from simulator.concrete.engine import MAX_THREADS
from simulator.controls.state import ControlState
from simulator.replay import compare_stats, replay_log
from simulator.session import Session
from simulator.sessionlog import SIGNATURE, read_log
from tests.simulator.session_helpers import scenario_on, small_tunnel

RULES = {
    "target_thickness_mm": 20,
    "assessed_region": "left_wall&chainage:15-16",
    "requirements": [{"metric": "adhesion_ratio", "op": ">=", "value": 0.6},
                     {"metric": "coverage_ratio", "op": ">=", "value": 0.05}],
    "ending_conditions": [{"metric": "sprayed_m3", "op": ">=", "value": 0.05}],
}


def _pattern(step: int) -> ControlState:
    """Another operator: sweep left and right, creeping up, spraying, pumping up once."""
    sweep = 0.3 if (step // 90) % 2 == 0 else -0.3
    buttons = ["spray"] + (["pump_up"] if step == 40 else [])
    return ControlState({"boom_slew": sweep, "boom_lift": 0.03, "nozzle_tilt": 0.01}, buttons)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A real autopilot session recorded to a log, with its live statistics and thickness field."""
    env = small_tunnel()
    folder = tmp_path_factory.mktemp("replay")
    log_path = folder / "session.soelog"
    session = Session(scenario_on(env, **RULES), seed=11, environment=env, log_path=log_path)
    operators.drive(session, operators.create("autopilot"))
    session.close()
    stats = session.snapshot()
    stats_path = folder / "stats.json"
    stats_path.write_text(json.dumps({"stats": stats}))
    env_path = env.save(folder / "tunnel.npz")
    return {"log": log_path, "stats": stats, "stats_path": stats_path, "env_path": env_path,
            "thickness": session.env.thickness.copy(), "evaluation": session.evaluation}


@pytest.mark.parametrize("threads", sorted({1, MAX_THREADS, None}, key=str))
def test_replay_is_bit_identical(recorded, threads):
    """Recorded on one engine thread (as a station runs); replayed on any number of them."""
    replay = replay_log(recorded["log"], environment=small_tunnel(), threads=threads)
    assert replay.session.engine.threads == (MAX_THREADS if threads is None else threads)
    assert replay.complete
    assert replay.stats == recorded["stats"]
    assert np.array_equal(replay.session.env.thickness, recorded["thickness"])
    assert replay.session.evaluation.to_dict() == recorded["evaluation"].to_dict()
    assert replay.final_stats == recorded["stats"]
    assert recorded["stats"][metrics.SPRAYED_M3.name] >= 0.05
    assert recorded["stats"][metrics.GOOD_POSE_RATIO.name] > 0.5  # the autopilot really sprayed


def test_the_log_header_holds_what_the_session_depends_on(recorded):
    header, reader = read_log(recorded["log"])
    assert header["seed"] == 11
    assert header["dt"] == pytest.approx(1 / 60)
    assert header["scenario"]["requirements"][0]["metric"] == "adhesion_ratio"
    assert header["model"]["optimum_distance_m"] > 0
    assert header["software"]["simulator"]
    assert header["software"]["build"] == build_id()
    assert header["environment_hash"] == small_tunnel().content_hash
    assert sum(1 for _ in reader) == round(recorded["stats"][metrics.TIME_S.name] * 60)


def test_verify_passes_on_the_real_statistics(recorded, capsys):
    status = main(["replay", str(recorded["log"]), "--verify", str(recorded["stats_path"]),
                   "--environment", str(recorded["env_path"]), "--quiet"])
    assert status == 0
    err = capsys.readouterr().err
    assert "bit-identical" in err
    assert "another build" not in err and "warning" not in err


def test_verify_with_the_progress_bar(recorded, capsys):
    # the command as docs/session.md gives it, without --quiet: the bar counts the steps replayed
    status = main(["replay", str(recorded["log"]), "--verify", str(recorded["stats_path"]),
                   "--environment", str(recorded["env_path"])])
    assert status == 0
    err = capsys.readouterr().err
    assert "bit-identical" in err
    assert "replay" in err and "step" in err


def test_verify_names_the_tampered_metric(recorded, tmp_path, capsys):
    stats = dict(recorded["stats"])
    stats[metrics.ADHESION_RATIO.name] += 0.01
    path = tmp_path / "tampered.json"
    path.write_text(json.dumps({"stats": stats}))
    status = main(["replay", str(recorded["log"]), "--verify", str(path),
                   "--environment", str(recorded["env_path"]), "--quiet"])
    assert status == 1
    err = capsys.readouterr().err
    assert "adhesion_ratio" in err and "coverage_ratio" not in err


def test_verify_rejects_a_tampered_log(recorded, tmp_path, capsys):
    data = bytearray(recorded["log"].read_bytes())
    data[len(data) // 2] ^= 0x01
    path = tmp_path / "tampered.soelog"
    path.write_bytes(bytes(data))
    status = main(["replay", str(path), "--verify", str(recorded["stats_path"]),
                   "--environment", str(recorded["env_path"]), "--quiet"])
    assert status == 2
    assert "altered" in capsys.readouterr().err


def test_a_bad_thread_count_is_refused_before_anything_runs(recorded, capsys):
    status = main(["replay", str(recorded["log"]), "--environment", str(recorded["env_path"]),
                   "--threads", "0", "--quiet"])
    assert status == 2
    assert "threads must be a whole number" in capsys.readouterr().err


def test_a_log_with_other_controls_does_not_verify(recorded, tmp_path):
    """A consistent log of different controls replays fine but does not reproduce the stats."""
    env = small_tunnel()
    path = tmp_path / "other.soelog"
    session = Session(scenario_on(env, **RULES), seed=11, environment=env, log_path=path)
    while not session.ended:
        session.step(_pattern(session.steps + 45))
    replay = replay_log(path, environment=env)
    assert replay.complete
    differences = compare_stats(recorded["stats"], replay.stats)
    adhered = next(d for d in differences if d.key == "adhered_m3")
    assert adhered.reported == recorded["stats"]["adhered_m3"] and adhered.replayed == replay.stats["adhered_m3"]
    assert str(adhered).startswith("adhered_m3: reported ")


def test_a_crashed_session_replays_up_to_its_last_block(recorded, tmp_path):
    data = recorded["log"].read_bytes()
    offsets, offset = [], len(SIGNATURE)
    while offset < len(data):  # record starts: signature, then 16-byte frames and payloads
        offsets.append(offset)
        offset += 16 + struct.unpack_from("<I", data, offset + 8)[0]
    path = tmp_path / "crashed.soelog"
    path.write_bytes(data[: offsets[3] + 20])  # the header, two blocks, and a torn third
    replay = replay_log(path, environment=small_tunnel())
    assert not replay.complete and replay.problem
    assert replay.steps == 120
    assert replay.session.time_s == pytest.approx(replay.steps / 60)


def test_a_log_from_another_build_of_the_simulator_says_so(tmp_path, monkeypatch, capsys):
    """The header names the build that recorded it; a replay on another build warns, and a
    failed verification there points at it (the difference may come from the changed code)."""
    env = small_tunnel()
    path = tmp_path / "other-build.soelog"
    with monkeypatch.context() as patch:
        patch.setattr("simulator.session.build_id", lambda: "0123456789abcdef")
        session = Session(scenario_on(env, **RULES), seed=11, environment=env, log_path=path)
        for step in range(120):
            session.step(_pattern(step))
        session.close()
    assert read_log(path)[0]["software"]["build"] == "0123456789abcdef"
    stats = session.snapshot()
    stats_path, env_path = tmp_path / "stats.json", env.save(tmp_path / "tunnel.npz")
    stats_path.write_text(json.dumps({"stats": stats}))

    # the same physics on both builds: it still verifies, with the warning
    status = main(["replay", str(path), "--verify", str(stats_path), "--environment", str(env_path), "--quiet"])
    err = capsys.readouterr().err
    assert status == 0
    assert "recorded by build 0123456789abcdef of the simulator" in err and f"this is build {build_id()}" in err

    stats[metrics.SPRAYED_M3.name] *= 2
    stats_path.write_text(json.dumps({"stats": stats}))
    status = main(["replay", str(path), "--verify", str(stats_path), "--environment", str(env_path), "--quiet"])
    err = capsys.readouterr().err
    assert status == 1
    assert "sprayed_m3" in err and "another build of the simulator" in err
