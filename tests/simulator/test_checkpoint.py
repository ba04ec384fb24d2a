"""A session goes on from its checkpoint bit for bit; a log's stretches replay side by side to
the same result; a forged or broken checkpoint is caught and changes no verdict."""

import hashlib
import json
import struct
import zlib

import numpy as np
import pytest

from simulator import metrics, operators
from simulator.checkpoint import CheckpointError, StateReader, StateWriter
from simulator.cli import main
from simulator.replay import replay_log
from simulator.session import Session, SessionError
from simulator.sessionlog import SIGNATURE, LogReader, log_checkpoints
from tests.simulator.session_helpers import scenario_on, small_tunnel

# Field rules (coverage, a percentile, bottom-up order) keep a summary and arrival ranks across
# the checkpoint; the counters keep the running totals.
RULES = {
    "target_thickness_mm": 20,
    "assessed_region": "left_wall&chainage:14-17",
    "requirements": [{"metric": "adhesion_ratio", "op": ">=", "value": 0.6},
                     {"metric": "coverage_ratio", "op": ">=", "value": 0.05},
                     {"metric": "thickness_p10_mm", "op": ">=", "value": 1},
                     {"metric": "bottom_up_score", "op": ">=", "value": 0.0}],
    "ending_conditions": [{"metric": "sprayed_m3", "op": ">=", "value": 0.06}],
}
CHECKPOINT_AT = 701  # not a step on which the field is summarised


class _Operator:
    """The autopilot, with the oscillation switched on and the pump turned up early on."""

    def __init__(self) -> None:
        self.autopilot = operators.create("autopilot")

    def reset(self, session) -> None:
        self.autopilot.reset(session)

    def controls(self, session):
        controls = self.autopilot.controls(session)
        extra = {40: "oscillation", 90: "pump_up"}.get(session.steps)
        if extra:
            controls = controls.replace(buttons={extra: True})
        return controls


def _run(env, folder, every_s=2.0, checkpoint_at=None):
    """A recorded autopilot session; its controls, step results, final statistics, and the
    checkpoint taken after ``checkpoint_at`` steps."""
    log_path = folder / "session.soelog"
    session = Session(scenario_on(env, **RULES), seed=5, environment=env, log_path=log_path,
                      checkpoint_every_s=every_s)
    operator = _Operator()
    operator.reset(session)
    controls, results, checkpoint = [], [], None
    while not session.ended:
        if session.steps == checkpoint_at:
            checkpoint = session.checkpoint()
        controls.append(operator.controls(session))
        results.append(session.step(controls[-1]))
    session.close()
    return {"log": log_path, "controls": controls, "results": results, "stats": session.snapshot(),
            "path": session.path, "path_spraying": session.path_spraying,
            "thickness": session.env.thickness.copy(), "evaluation": session.evaluation.to_dict(),
            "checkpoint": checkpoint, "steps": session.steps}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    return _run(small_tunnel(), tmp_path_factory.mktemp("checkpoint"), checkpoint_at=CHECKPOINT_AT)


def _same_step(got, want) -> bool:
    return (got.step, got.time_s, got.ended) == (want.step, want.time_s, want.ended) and repr(got.events) == repr(
        want.events) and repr(got.split) == repr(want.split) and got.robot == want.robot and (
        got.evaluation == want.evaluation) and repr((got.nozzle, got.jet_dir)) == repr((want.nozzle, want.jet_dir))


def test_a_session_goes_on_from_its_checkpoint_bit_for_bit(recorded):
    assert recorded["steps"] > CHECKPOINT_AT + 300
    assert recorded["results"][CHECKPOINT_AT - 1].split.sprayed_m3 >= 0 and recorded["stats"]["sprayed_m3"] > 0
    header = LogReader(recorded["log"]).header
    session = Session.from_checkpoint(header, recorded["checkpoint"], environment=small_tunnel())
    assert session.steps == CHECKPOINT_AT and session.robot.oscillating
    assert session.settings.pump_m3h == 21.0  # the pump turned up before the checkpoint
    for step, (controls, want) in enumerate(zip(recorded["controls"][CHECKPOINT_AT:], recorded["results"][CHECKPOINT_AT:],
                                                strict=True), CHECKPOINT_AT + 1):
        got = session.step(controls)
        assert _same_step(got, want), f"step {step} differs"
    assert session.ended
    assert session.snapshot() == recorded["stats"]
    assert np.array_equal(session.env.thickness, recorded["thickness"])
    assert recorded["stats"][metrics.BOTTOM_UP_SCORE.name] != 0.0  # the arrivals were carried over


def test_writing_checkpoints_changes_nothing(recorded, tmp_path):
    """The same session without any checkpoint in its log ends with the same statistics."""
    plain = _run(small_tunnel(), tmp_path, every_s=None)
    assert plain["stats"] == recorded["stats"]
    assert log_checkpoints(plain["log"])[0] == {}
    found, spraying = log_checkpoints(recorded["log"])
    assert sorted(found) == list(range(120, recorded["steps"], 120))
    assert len(spraying) == recorded["steps"]
    assert list(spraying) == [controls.button("spray") for controls in recorded["controls"]]


@pytest.mark.parametrize("workers", [2, 3, 8])
def test_a_log_replays_in_stretches_side_by_side_to_the_same_result(recorded, workers):
    replay = replay_log(recorded["log"], environment=small_tunnel(), workers=workers)
    assert len(replay.stretches) == min(workers, len(log_checkpoints(recorded["log"])[0]) + 1)
    assert replay.stretches[0][0] == 0 and replay.stretches[-1][1] == recorded["steps"]
    assert all(a[1] == b[0] for a, b in zip(replay.stretches, replay.stretches[1:], strict=False))
    assert replay.complete and not replay.stretch_problem
    assert replay.stats == recorded["stats"]
    assert replay.session.evaluation.to_dict() == recorded["evaluation"]
    assert np.array_equal(replay.session.env.thickness, recorded["thickness"])
    # the nozzle path (for the report's plot) is the whole session's, not the last stretch's
    assert np.array_equal(replay.path, recorded["path"])
    assert np.array_equal(replay.path_spraying, recorded["path_spraying"])


# --- forged and broken checkpoints ---------------------------------------------------------

def _records(data: bytes):
    offset = len(SIGNATURE)
    while offset < len(data):
        tag, count, length, _ = struct.unpack_from("<4sIII", data, offset)
        yield tag, count, data[offset + 16:offset + 16 + length]
        offset += 16 + length


def _forge(source, target, change):
    """Rewrite the log ``source`` into ``target`` with ``change(tag, count, payload)`` applied
    to each record's payload, every checksum and the content hash made anew: what a station
    that wanted a better verdict could write."""
    out = bytearray(SIGNATURE)
    for tag, count, payload in _records(source.read_bytes()):
        payload = change(tag, count, payload)
        if tag == b"END_":
            end = json.loads(zlib.decompress(payload))
            end["sha256"] = hashlib.sha256(bytes(out)).hexdigest()
            payload = zlib.compress(json.dumps(end, sort_keys=True).encode())
        head = struct.pack("<4sII", tag, count, len(payload))
        out += head + struct.pack("<I", zlib.crc32(payload, zlib.crc32(head))) + payload
    target.write_bytes(bytes(out))
    return target


def _edit(checkpoint: bytes, edit) -> bytes:
    """The checkpoint with ``edit(values, arrays)`` applied to its values and arrays."""
    values, arrays = StateReader(checkpoint).contents()
    edit(values, arrays)
    out = StateWriter()
    for name, value in values.items():
        out.value(name, value)
    for name, array in arrays.items():
        out.array(name, array)
    return out.encode()


def _more_adhered(values, arrays):
    values["engine.totals"]["adhered_m3"] *= 1.5


def test_a_forged_checkpoint_sends_the_replay_back_to_the_start(recorded, tmp_path):
    """Every checkpoint claims more adhered concrete: the stretch before the one replayed here
    does not end where it starts, so the log is replayed from the start, to the true result."""
    forged = _forge(recorded["log"], tmp_path / "forged.soelog",
                    lambda tag, count, payload: _edit(payload, _more_adhered) if tag == b"CKPT" else payload)
    replay = replay_log(forged, environment=small_tunnel(), workers=2)
    assert replay.stretches == ()
    assert "does not reach the log's checkpoint at step" in replay.stretch_problem
    assert replay.stats == recorded["stats"]


def test_a_checkpoint_that_does_not_read_sends_the_replay_back_to_the_start(recorded, tmp_path):
    forged = _forge(recorded["log"], tmp_path / "junk.soelog",
                    lambda tag, count, payload: zlib.compress(b"junk") if tag == b"CKPT" else payload)
    replay = replay_log(forged, environment=small_tunnel(), workers=2)
    assert replay.stretches == () and "checkpoint data" in replay.stretch_problem
    assert replay.stats == recorded["stats"]


def test_a_stretch_whose_process_dies_sends_the_replay_back_to_the_start(recorded, monkeypatch):
    import os

    import simulator.replay as replay_module

    monkeypatch.setattr(replay_module, "_replay_stretch", lambda *args: os._exit(3))
    replay = replay_log(recorded["log"], environment=small_tunnel(), workers=2)
    assert replay.stretches == () and "ended without an answer" in replay.stretch_problem
    assert replay.stats == recorded["stats"]


def _set(name, value):
    def edit(values, arrays):
        values[name] = value
    return edit


def _set_array(name, change):
    def edit(values, arrays):
        arrays[name] = change(arrays[name].copy())
    return edit


def _drop(name):
    def edit(values, arrays):
        values.pop(name, None)
        arrays.pop(name, None)
    return edit


def _negative(array):
    array[0] = -1.0
    return array


def _beyond(array):
    if not len(array):
        return np.array([10 ** 9], dtype=array.dtype)
    array[-1] = 10 ** 9
    return array


@pytest.mark.parametrize("edit, field", [
    (_set("session.time_s", 1.0), "session.time_s"),
    (_set("session.steps", -3), "session.steps"),
    (_set("session.settings", {"pump_m3h": 20.0, "colour": "red"}), "session.settings"),
    (_set("session.field_cache", {"not_a_metric": 1.0}), "session.field_cache"),
    (_set("session.last_signature", [[], []]), "session.last_signature"),
    (_set("session.evaluation", {"states": ["maybe"]}), "session.evaluation"),
    (_drop("session.popped"), "session.popped"),
    (_set_array("env.thickness.values", _negative), "env.thickness"),
    (_set_array("env.thickness.index", _beyond), "env.thickness.index"),
    (_set_array("engine.fresh", lambda a: a.astype(np.int64)), "engine.fresh"),
    (_set_array("engine.fresh", _negative), "engine.fresh"),
    (_set_array("engine.fresh_time_code", _beyond), "engine.fresh_time_code"),
    (_set_array("engine.touched", lambda a: a[::-1].copy()), "engine.touched"),
    (_set_array("session.arrived_at.values", _beyond), "session.arrived_at"),
    (_set("engine.rng", {"bit_generator": "MT19937"}), "engine.rng"),
    (_set("engine.totals", {"sprayed_m3": 1.0}), "engine.totals"),
    (_set("robot.flags", {"pose_count": 1, "posed": 1, "floor_set": 1, "nearest_shape": 99}), "robot.flags"),
    (_set("robot.latched", {"boom_slew": 7.0}), "robot.latched"),
    (_set_array("robot.joints", lambda a: a[:2]), "robot.joints"),
    (_set("robot.time_s", float("nan")), "robot.time_s"),
    (_set("procedure", {"sequence_errors": "many"}), "procedure"),
    (_set_array("washing.washed", _beyond), "washing.washed"),
])
def test_a_bad_checkpoint_is_refused_naming_the_field(recorded, edit, field):
    header = LogReader(recorded["log"]).header
    with pytest.raises(CheckpointError) as caught:
        Session.from_checkpoint(header, _edit(recorded["checkpoint"], edit), environment=small_tunnel())
    assert caught.value.field == field, str(caught.value)


def test_the_replay_command_replays_stretches_side_by_side(recorded, tmp_path, capsys):
    env_path = small_tunnel().save(tmp_path / "tunnel.npz")
    stats_path = tmp_path / "stats.json"
    stats_path.write_text(json.dumps({"stats": recorded["stats"]}))
    assert main(["replay", str(recorded["log"]), "--environment", str(env_path), "--workers", "2",
                 "--verify", str(stats_path), "--quiet"]) == 0
    out = capsys.readouterr()
    assert "in 2 stretches side by side" in out.out
    assert "bit-identical" in out.err
    assert main(["replay", str(recorded["log"]), "--environment", str(env_path), "--workers", "0"]) == 2
    assert "--workers must be at least 1" in capsys.readouterr().err


# --- the codec -----------------------------------------------------------------------------

def test_values_and_arrays_come_back_as_written():
    out = StateWriter()
    out.value("a.number", 0.1 + 0.2)
    out.value("a.nan", float("nan"))
    out.value("a.names", ["spray", "water"])
    arrays = {"f": np.linspace(-1, 1, 7).reshape(7, 1) * [1.0, 1e-300, np.pi],
              "i": np.arange(-5, 5, dtype=np.int64), "n": np.arange(3, dtype=np.int32),
              "b": np.array([True, False, True]), "empty": np.zeros((0, 3))}
    for name, array in arrays.items():
        out.array(name, array)
    out.sparse("s", np.array([0.0, 2.5, 0.0, -1.0]))
    state = StateReader(out.encode())
    assert state.number("a.number") == 0.1 + 0.2
    assert np.isnan(state.number("a.nan", finite=False))
    with pytest.raises(CheckpointError, match="a.nan: nan is out of range"):
        state.number("a.nan")
    assert state.raw("a.names") == ["spray", "water"]
    for name, array in arrays.items():
        got = state.array(name, array.dtype, array.shape)
        assert got.dtype == array.dtype and np.array_equal(got, array) and got.tobytes() == array.tobytes()
    assert np.array_equal(state.sparse("s", np.float64, 4), [0.0, 2.5, 0.0, -1.0])
    with pytest.raises(CheckpointError, match="s: holds a value outside 0.0"):
        state.sparse("s", np.float64, 4, low=0.0)
    with pytest.raises(CheckpointError, match="f: expected shape"):
        state.array("f", np.float64, (3, 7))
    with pytest.raises(CheckpointError, match="i: expected int32"):
        state.array("i", np.int32)
    with pytest.raises(CheckpointError, match="missing: missing"):
        state.array("missing", np.float64)


def test_a_checkpoint_that_unpacks_beyond_the_bound_is_refused(monkeypatch):
    import simulator.checkpoint as checkpoint

    out = StateWriter()
    out.array("big", np.zeros(100_000))
    data = out.encode()
    monkeypatch.setattr(checkpoint, "MAX_CHECKPOINT_BYTES", 100_000)
    with pytest.raises(CheckpointError, match="size: more than 100,000 bytes unpacked"):
        StateReader(data)


def test_an_array_table_pointing_outside_the_data_is_refused():
    out = StateWriter()
    out.array("a", np.arange(4.0))
    raw = zlib.decompress(out.encode())
    (length,) = struct.unpack_from("<Q", raw)
    document = json.loads(raw[8:8 + length])
    document["arrays"]["a"]["offset"] = 8
    text = json.dumps(document).encode()
    forged = zlib.compress(struct.pack("<Q", len(text)) + text + raw[8 + length:])
    with pytest.raises(CheckpointError, match="a: the array's bytes are not where the table says"):
        StateReader(forged).array("a", np.float64)


@pytest.mark.parametrize("document", [b"[" * 100_000 + b"]" * 100_000, b"{not json", b'{"format": 9}', b"[]"])
def test_a_document_that_is_not_a_checkpoint_is_refused(document):
    with pytest.raises(CheckpointError, match="checkpoint (data|format)"):
        StateReader(zlib.compress(struct.pack("<Q", len(document)) + document))


@pytest.mark.parametrize("every_s", [0, -1.0, float("nan"), float("inf")])
def test_a_checkpoint_interval_that_is_no_time_is_refused(every_s, tmp_path):
    with pytest.raises(SessionError, match="checkpoint_every_s must be a positive number of seconds"):
        Session(scenario_on(small_tunnel(), **RULES), environment=small_tunnel(), log_path=tmp_path / "a.soelog",
                checkpoint_every_s=every_s)
    assert not (tmp_path / "a.soelog").exists()
