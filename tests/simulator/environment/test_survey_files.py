"""Survey files as surveyors export them, through ``env build --from procedural --profile FILE``.

Each row writes a small profile file and checks what the user sees: the summary of a build
(how the file was read, the columns used, points read and dropped, a gap, the rock added) or
the one-line refusal, with nothing written.
"""

from __future__ import annotations

import codecs
import hashlib
import json
import re

import numpy as np
import pytest

from simulator.cli import main
from simulator.environment import profiles

TRUTH = profiles.horseshoe(6.0, 5.0)


def shots(count: int = 240, seed: int = 0) -> np.ndarray:
    """Shuffled survey shots of a 6 x 5 m horseshoe, noisy by 5 mm, in site coordinates."""
    rng = np.random.default_rng(seed)
    pts = TRUTH.position(rng.uniform(0.0, TRUTH.perimeter, count)) + rng.normal(0.0, 0.005, (count, 2))
    return pts + [12.5, 101.0]


def rows(points: np.ndarray, separator: str = " ", decimal: str = ".", fmt: str = "{:.3f}") -> list[str]:
    return [separator.join(fmt.format(v).replace(".", decimal) for v in point) for point in points]


def text(lines: list[str], encoding: str = "utf-8", bom: bytes = b"") -> bytes:
    return bom + ("\n".join(lines) + "\n").encode(encoding)


P = shots()
ARCH = P[P[:, 1] > 101.4]
NUMBERED = [f"{i + 1} {x:.3f} {z:.3f}" for i, (x, z) in enumerate(P)]
CHAINAGE = [f"{x:.3f}\t1250.000\t{z:.3f}" for x, z in P]
NAMED = ["Y X Z"] + [f"{1250 + 0.01 * i:.3f} {x:.3f} {z:.3f}" for i, (x, z) in enumerate(P)]
FAR = np.vstack([P, [[80.0, 140.0], [-40.0, 101.0], [12.0, 180.0]]])
FEW_BAD = rows(P[:200]) + ["nan nan", "1.0 inf", "12.0 abc"] + rows(P[200:])
MANY_BAD = rows(P[:150]) + ["nan nan"] * 60
GARBAGE = (["JOB 4711 heading 3", "========"] + rows(P[:100]) + ["---- page 2 ----", "12.5 x 3.0", "1.2.3 4", ""]
           + rows(P[100:]) + ["*** end ***"])
NEAR = np.vstack([P, (P[:6] - [12.5, 101.0]) * 0.6 + [12.5, 101.8]])  # shots on a pipe inside
MM = P * 1000.0

SIX_BY_FIVE = r"profile       (5\.9\d|6\.0\d) x (4\.9\d|5\.0\d) m"  # read right, whatever the format

# name, file bytes, extra options, summary lines expected (regexes)
BUILDS = [
    ("space", text(["# profile at ch 1250, metres"] + rows(P)), [],
     [r"UTF-8, space-separated, decimal points", r"x = column 1, height = column 2 of 2\n",
      r"points read   240 \(1 header or comment line skipped\)", r"dropped       0\n"]),
    ("tab", text(["x\theight"] + rows(P, "\t")), [], [r"tab-separated, decimal points"]),
    ("comma", text(["x,height"] + rows(P, ",")), [], [r"comma-separated, decimal points"]),
    ("comma and space", text(["x, height"] + rows(P, ", ")), [], [r"comma-separated, decimal points", SIX_BY_FIVE]),
    ("typeset minus signs", text(rows(P - [12.5, 101.0], "\t", ",")).replace(b"-", "\u2212".encode()), [],
     [r"tab-separated, decimal commas", r"points read   240\n", SIX_BY_FIVE]),
    ("semicolon decimal comma latin-1", text(["Rechtswert;Höhe (m)"] + rows(P, ";", ","), "latin-1"), [],
     [r"Windows-1252, semicolon-separated, decimal commas", SIX_BY_FIVE]),
    ("utf-16 BOM decimal comma", text(["Querprofil;Höhe"] + rows(P, ";", ","), "utf-16-le", codecs.BOM_UTF16_LE),
     [], [r"UTF-16, semicolon-separated, decimal commas", SIX_BY_FIVE]),
    ("utf-8 BOM", text(["x;z"] + rows(P, ";"), "utf-8", codecs.BOM_UTF8), [], [r"UTF-8 with BOM, semicolon"]),
    ("space decimal comma", text(rows(P, " ", ",")), [],
     [r"space-separated, decimal commas", SIX_BY_FIVE]),
    ("tab decimal comma", text(rows(P, "\t", ",")), [], [r"tab-separated, decimal commas"]),
    ("trailing separators and CRLF", text([r + ";" for r in rows(P, ";")]).replace(b"\n", b"\r\n"), [],
     [r"semicolon-separated", r"points read   240\n"]),
    ("utf-16 BE without BOM", text(["x y"] + rows(P), "utf-16-be"), [], [r"UTF-16 BE, space-separated"]),
    ("mixed garbage", text(GARBAGE), [],
     [r"points read   242 \(4 header or comment lines skipped\)",
      r"dropped       2: 2 unreadable \(first unusable line 104: '12.5 x 3.0'\)", SIX_BY_FIVE]),
    ("stray shots", text(rows(NEAR)), [], [r"dropped       6: 6 stray shots", SIX_BY_FIVE]),
    ("NaN, inf and a bad line", text(FEW_BAD), [],
     [r"points read   243\n", r"dropped       3: 2 NaN or infinite, 1 unreadable \(first unusable line 201: 'nan nan'\)"]),
    ("far strays", text(rows(FAR)), [], [r"dropped       3: 3 far off the profile", SIX_BY_FIVE]),
    ("open arch", text(rows(ARCH)), [],
     [r"open arch     no points along the invert for 5\.\d\d m \(x -2\.\d\d \.\. 2\.\d\d m\): closed with a flat invert"]),
    ("numbered points", text(NUMBERED), [],
     [r"x = column 2, height = column 3 of 3 \(column 1 numbers the points\)"]),
    ("chainage column", text(CHAINAGE), [],
     [r"x = column 1, height = column 3 of 3 \(column 2 is about constant \(1250: a chainage\?\)\)"]),
    ("height first", text(["Z;X"] + [f"{z:.3f};{x:.3f}" for x, z in P]), [],
     [r"x = column 2, height = column 1 of 2 \(named 'X' and 'Z' in the header\)", SIX_BY_FIVE]),
    ("named columns", text(NAMED), [], [r"x = column 2, height = column 3 of 3 \(named 'X' and 'Z' in the header\)"]),
    ("default roughness", text(rows(P)), [],
     [r"rock          overbreak 0\.15 m, look-outs 0\.1 m per 4 m round beyond the profile line "
      r"\(overbreak and look-outs by default; --design-line for none\)"]),
    ("design line", text(rows(P)), ["--design-line"],
     [r"rock          none: the surface is the profile line \(--design-line\)"]),
    ("own overbreak", text(rows(P)), ["--overbreak", "0.1"],
     [r"rock          overbreak 0\.1 m, look-outs 0\.1 m .*\(look-outs by default; --design-line for none\)"]),
]

REFUSALS = [
    ("ambiguous commas", text(rows(P, ",", ",")), [], r"may be decimal commas; separate the columns"),
    ("mostly NaN", text(MANY_BAD), [], r"60 of 210 lines of numbers are unusable \(60 with NaN or infinity"),
    ("all NaN", text(["nan;nan"] * 30), [], r"at least 8 valid points, got 0 of 30 lines of numbers \(30 not finite"),
    ("thousands separators", text([f"{x:,.3f};{z:,.3f}".translate(str.maketrans(",.", ".,")) for x, z in P + 1000.0]),
     [], r"line 1 has '1\.01\d,\d{3}', a number with both a decimal and a thousands separator"),
    ("binary garbage", bytes(range(256)) * 8, [], r"not a text file|no x, height"),
    ("words only", text(["survey of the heading", "see the drawing"]), [], r"no x, height number pairs"),
    ("named points", text([f"P{i} {x:.3f} {z:.3f}" for i, (x, z) in enumerate(P)]), [],
     r"its lines start with a name \('P0 "),
    ("one column", text([f"{x:.3f}" for x in P[:, 0]]), [], r"one number a line"),
    ("millimetres", text(rows(MM, ";")), [], r"millimetres: divide by 1000"),
    ("design line with overbreak", text(rows(P)), ["--design-line", "--overbreak", "0.2"],
     r"--design-line builds the line as it is: it takes no --overbreak 0.2"),
    ("absurd size", text(rows(P * 14.0)), ["--spacing", "0.02", "--length", "60"],
     r"8\d\.?\d* x 70 m profile over 60 m at 0\.02 m spacing makes about [\d,]+ vertices, more than the limit "
     r"of 10,000,000; check the profile's units"),
]


def build(tmp_path, capsys, content: bytes, extra: list[str]):
    survey = tmp_path / "profile.csv"
    survey.write_bytes(content)
    out = tmp_path / "out.npz"
    argv = ["env", "build", "--from", "procedural", "--profile", str(survey), "--length", "1",
            "--spacing", "0.3", "--out", str(out), "--no-preview", "--quiet", *extra]
    code = main(argv)
    stdout, stderr = capsys.readouterr()
    return code, stdout, stderr, out


@pytest.fixture
def station(tmp_path, monkeypatch):
    monkeypatch.setenv("SOE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("SOE_STORE_DIR", raising=False)


@pytest.mark.parametrize("name, content, extra, expected", BUILDS, ids=[row[0] for row in BUILDS])
def test_a_survey_file_builds_and_the_summary_says_how_it_was_read(tmp_path, capsys, station,
                                                                   name, content, extra, expected):
    code, stdout, stderr, out = build(tmp_path, capsys, content, extra)
    assert code == 0, stderr
    assert out.is_file()
    for pattern in expected:
        assert re.search(pattern, stdout), f"{pattern!r} not in\n{stdout}"
    assert "profile       " in stdout


@pytest.mark.parametrize("name, content, extra, message", REFUSALS, ids=[row[0] for row in REFUSALS])
def test_a_survey_file_that_cannot_be_read_right_is_refused_and_nothing_is_written(
        tmp_path, capsys, station, name, content, extra, message):
    code, stdout, stderr, out = build(tmp_path, capsys, content, extra)
    assert code == 2
    assert stderr.startswith("error: ") and "Traceback" not in stderr
    assert re.search(message, stderr), stderr
    assert not list(tmp_path.glob("*.npz")) and not list(tmp_path.glob("*.png"))
    assert not (tmp_path / "cache").exists() or not list((tmp_path / "cache").rglob("*.npz"))


def test_the_recipe_records_the_survey_file_and_its_sha256(tmp_path, capsys, station):
    content = text(["x;z"] + rows(P, ";", ","))
    code, stdout, _, out = build(tmp_path, capsys, content, ["--design-line"])
    assert code == 0
    assert main(["env", "info", str(out), "--json"]) == 0
    recipe = json.loads(capsys.readouterr().out)["recipe"]
    digest = hashlib.sha256(content).hexdigest()
    assert recipe["profile_params"]["file"] == "profile.csv"
    assert recipe["profile_params"]["sha256"] == digest
    assert recipe["overbreak"] == 0.0 and recipe["lookout"] == 0.0
    assert f"sha256 {digest[:16]}" in stdout


def test_a_decimal_comma_file_builds_the_tunnel_a_decimal_point_file_does(tmp_path, capsys, station):
    code, _, _, out = build(tmp_path, capsys, text(rows(P, ";", ",")), ["--design-line"])
    assert code == 0
    assert main(["env", "info", str(out), "--json"]) == 0
    commas = json.loads(capsys.readouterr().out)
    code, _, _, out = build(tmp_path, capsys, text(rows(P, " ")), ["--design-line"])
    assert code == 0
    assert main(["env", "info", str(out), "--json"]) == 0
    points = json.loads(capsys.readouterr().out)
    assert commas["content_hash"] == points["content_hash"]
    width = commas["bounds_m"]["max"][0] - commas["bounds_m"]["min"][0]
    assert width == pytest.approx(6.0, abs=0.05)
