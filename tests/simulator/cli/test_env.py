"""``python -m simulator env``: builds from every source, info, list, and clear refusals."""

from __future__ import annotations

import io
import json
import re
import sys

import numpy as np
import pytest
import trimesh

from simulator.cli import main
from simulator.environment import procedural, profiles
from tests.simulator.environment import scans


def run(capsys, *argv):
    code = main(["env", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_procedural_build_writes_the_file_preview_and_summary(tmp_path, capsys):
    out = tmp_path / "drift.npz"
    code, text, _ = run(capsys, "build", "--from", "procedural", "--length", "6", "--spacing", "0.2",
                        "--bolts", "1.5", "--out", str(out), "--quiet")
    assert code == 0
    assert out.is_file() and (tmp_path / "drift.png").is_file()
    for words in ("triangles out", "spacing       mean", "content hash", "preview"):
        assert words in text
    code, info, _ = run(capsys, "info", str(out))
    assert code == 0
    for name in ("invert", "left_wall", "crown", "right_wall", "face"):
        assert name in info
    digest = [line.split()[-1] for line in text.splitlines() if "content hash" in line][0]
    assert digest in info
    code, raw, _ = run(capsys, "info", str(out), "--json")
    facts = json.loads(raw)
    assert facts["content_hash"] == digest
    assert facts["triangles"] > 0 and sum(r["vertices"] for r in facts["regions"]) == facts["vertices"]


def test_a_shuffled_noisy_profile_file_builds_a_correct_tunnel(tmp_path, capsys):
    rng = np.random.default_rng(3)
    truth = profiles.d_shaped(5.0, 4.5)
    shots = truth.position(rng.uniform(0, truth.perimeter, 500)) + rng.normal(0, 0.01, (500, 2))
    profile = tmp_path / "survey.txt"
    profile.write_text("# surveyed profile, metres\n" + "\n".join(f"{x:.3f}\t{z:.3f}" for x, z in shots))
    out = tmp_path / "d.npz"
    code, _, _ = run(capsys, "build", "--from", "procedural", "--profile", str(profile), "--length", "5",
                     "--spacing", "0.15", "--overbreak", "0", "--lookout", "0", "--out", str(out),
                     "--no-preview", "--quiet")
    assert code == 0
    code, raw, _ = run(capsys, "info", str(out), "--json")
    facts = json.loads(raw)
    lo, hi = np.array(facts["bounds_m"]["min"]), np.array(facts["bounds_m"]["max"])
    assert hi[0] - lo[0] == pytest.approx(5.0, abs=0.05)
    assert hi[2] - lo[2] == pytest.approx(4.5, abs=0.05)
    assert all(row["vertices"] > 0 for row in facts["regions"])


def test_scan_build_reports_points_noise_holes_and_time(tmp_path, capsys):
    cloud = scans.write(scans.straight_scan().points, tmp_path / "heading.laz")
    out = tmp_path / "scan.npz"
    code, text, _ = run(capsys, "build", "--from", "scan", str(cloud), "--spacing", "0.15",
                        "--out", str(out), "--no-preview", "--quiet")
    assert code == 0
    assert "points in     160,000" in text
    for words in ("dropped", "holes filled", "triangles out", "face found", " s\n"):
        assert words in text


def test_import_and_builtin_builds(tmp_path, capsys, monkeypatch):
    model = procedural.horseshoe_tunnel(length=8.0, spacing=0.3)
    stl = tmp_path / "model.stl"
    trimesh.Trimesh(model.vertices, model.faces).export(stl)
    code, text, _ = run(capsys, "build", "--from", "import", str(stl), "--spacing", "0.15",
                        "--out", str(tmp_path / "model.npz"), "--no-preview", "--quiet")
    assert code == 0 and "import model.stl" in text
    monkeypatch.setenv("SOE_CACHE_DIR", str(tmp_path / "cache"))
    code, text, _ = run(capsys, "build", "--from", "builtin", "cavern", "--spacing", "0.4",
                        "--out", str(tmp_path / "cavern.npz"), "--no-preview", "--quiet")
    assert code == 0 and "built-in cavern" in text
    code, text, _ = run(capsys, "list")
    assert code == 0 and text.splitlines()[0].startswith("drift")


def _plane(path):
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(0, 30, 30000), rng.uniform(0, 6, 30000), rng.normal(0, 0.01, 30000)])
    np.savetxt(path, points)


def _holed_mesh(path):
    model = procedural.horseshoe_tunnel(length=8.0, spacing=0.3)
    centre = model.vertices[model.faces].mean(axis=1)
    keep = ~((np.abs(centre[:, 1] - 4.0) < 0.4) & (centre[:, 2] > 4.5))
    trimesh.Trimesh(model.vertices, model.faces[keep]).export(path)


@pytest.mark.parametrize(
    "name, make, extra, message",
    [
        ("empty.xyz", lambda p: p.write_text(""), [], "empty"),
        ("empty.obj", lambda p: p.write_text(""), [], "empty"),
        ("garbage.ply", lambda p: p.write_bytes(bytes(range(256)) * 40), [], "not a readable PLY"),
        ("garbage.laz", lambda p: p.write_bytes(b"LASF" + bytes(500)), [], "LAS/LAZ"),
        ("garbage.xyz", lambda p: p.write_text("hello\nworld\n"), [], "no lines of x, y, z"),
        ("nan.xyz", lambda p: p.write_text("nan nan nan\n" * 3000), [], "valid points"),
        ("plane.xyz", _plane, [], "not a tunnel|only"),
        ("holed.stl", _holed_mesh, [], "hole.*--fill-holes"),
        ("mm.csv", lambda p: scans.write(scans.straight_scan().points[:30000] * 1000, p), [],
         "--units mm"),
        ("fine.csv", lambda p: scans.write(scans.straight_scan().points[:30000], p), ["--units", "yards"],
         "unknown units"),
    ],
)
def test_bad_inputs_give_a_clear_message_and_write_nothing(tmp_path, capsys, name, make, extra, message):
    path = tmp_path / name
    make(path)
    source = "import" if path.suffix in (".obj", ".stl") else "scan"
    out = tmp_path / "out.npz"
    code, _, err = run(capsys, "build", "--from", source, str(path), "--out", str(out), "--quiet",
                       "--spacing", "0.15", *extra)
    assert code == 2
    assert err.startswith("error: ") and "Traceback" not in err
    import re

    assert re.search(message, err), err
    assert not out.exists() and not list(tmp_path.glob("*.npz"))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["build", "--from", "scan", "--out", "x.npz"], "needs an input"),
        (["build", "--from", "procedural", "--profile", "oval", "--out", "x.npz"], "neither a profile"),
        (["build", "--from", "procedural", "--width", "6000", "--height", "5000", "--out", "x.npz"], "units"),
        (["build", "--from", "procedural", "--radius", "3", "--out", "x.npz"], "too tight"),
        (["build", "--from", "procedural", "--width", "90", "--height", "80", "--length", "100", "--out", "x.npz"],
         "makes about 1[0-9],[0-9,]+ vertices, more than the limit of 10,000,000"),
        (["build", "--from", "procedural", "--spacing", "0.1", "--max-vertices", "1000", "--out", "x.npz"],
         "more than the limit of 1,000"),
        (["build", "--from", "builtin", "mine", "--out", "x.npz"], "drift, curved, cavern"),
        (["build", "--from", "procedural", "--out", "no/such/folder/x.npz"], "does not exist"),
        (["info", "missing.npz"], "no such file"),
    ],
)
def test_bad_settings_give_a_clear_message(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, *argv)
    assert code == 2 and re.search(message, err) and "Traceback" not in err
    assert not list(tmp_path.glob("*.npz"))


def test_info_refuses_a_file_that_is_not_an_environment(tmp_path, capsys):
    path = tmp_path / "fake.npz"
    path.write_bytes(b"PK\x03\x04 not really")
    code, _, err = run(capsys, "info", str(path))
    assert code == 2 and "not a readable environment" in err


class Terminal(io.StringIO):
    """Stands in for a terminal on stderr (progress bars only draw on one)."""

    def isatty(self) -> bool:
        return True


def test_each_step_of_a_scan_build_has_a_progress_bar(tmp_path, monkeypatch, capsys):
    cloud = scans.write(scans.straight_scan().points[::2], tmp_path / "heading.ply")
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    code = main(["env", "build", "--from", "scan", str(cloud), "--spacing", "0.2",
                 "--out", str(tmp_path / "s.npz"), "--no-preview"])
    assert code == 0
    drawn = terminal.getvalue()
    for step in ("read", "find axis", "unwrap", "filter noise", "fill holes", "triangulate", "segment", "save"):
        assert f"{step}:" in drawn, step
    assert "80.0k/80.0k" in drawn


def test_the_rock_announced_is_the_rock_a_procedural_build_adds():
    import inspect

    from simulator.cli import env as env_cli

    defaults = inspect.signature(procedural.tunnel).parameters
    assert env_cli.DEFAULT_OVERBREAK == defaults["overbreak"].default
    assert env_cli.DEFAULT_LOOKOUT == defaults["lookout"].default
