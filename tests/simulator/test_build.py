"""The build fingerprint a session log records moves with the code and the robot models."""

from __future__ import annotations

import re

from simulator import build


def _package(root):
    (root / "concrete").mkdir(parents=True)
    (root / "robot" / "models").mkdir(parents=True)
    (root / "render" / "shaders").mkdir(parents=True)
    (root / "concrete" / "model.py").write_text("OPTIMUM_M = 1.5\n")
    (root / "robot" / "models" / "arm.urdf").write_text("<robot name='arm'/>\n")
    (root / "robot" / "models" / "arm.toml").write_text("nozzle_link = 'tip'\n")
    (root / "render" / "shaders" / "surface_fs.glsl").write_text("void main() {}\n")
    return root


def test_the_fingerprint_follows_the_code_and_the_robot_models(tmp_path):
    root = _package(tmp_path / "pkg")
    first = build.fingerprint(root)
    assert re.fullmatch(r"[0-9a-f]{16}", first)
    assert build.fingerprint(root) == first  # stable while nothing changes

    (root / "concrete" / "model.py").write_text("OPTIMUM_M = 1.6\n")
    second = build.fingerprint(root)
    assert second != first
    (root / "robot" / "models" / "arm.urdf").write_text("<robot name='arm2'/>\n")
    third = build.fingerprint(root)
    assert third != second
    (root / "robot" / "models" / "arm.toml").write_text("nozzle_link = 'tip2'\n")
    assert build.fingerprint(root) != third


def test_a_moved_source_is_another_build_and_a_shader_is_not(tmp_path):
    root = _package(tmp_path / "pkg")
    first = build.fingerprint(root)
    (root / "render" / "shaders" / "surface_fs.glsl").write_text("void main() { discard; }\n")
    assert build.fingerprint(root) == first  # what is drawn does not change a result
    (root / "concrete" / "model.py").rename(root / "concrete" / "curve.py")
    assert build.fingerprint(root) != first


def test_this_build_has_one_fingerprint():
    assert build.build_id() == build.fingerprint(build.PACKAGE)
    assert re.fullmatch(r"[0-9a-f]{16}", build.build_id())


def test_a_header_names_this_build_another_or_none():
    from simulator.replay import other_build

    assert other_build({"software": {"simulator": "0.1.0", "build": build.build_id()}}) is None
    another = other_build({"software": {"simulator": "0.1.0", "build": "ffffffffffffffff"}})
    assert "build ffffffffffffffff" in another and f"this is build {build.build_id()}" in another
    for header in ({"software": {"simulator": "0.1.0"}}, {"software": "garbage"}, {}):
        assert "does not say which build" in other_build(header)
