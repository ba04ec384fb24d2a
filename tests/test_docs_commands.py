"""The reader guides show only what exists: every command they give parses with SOE's own
argument parsers, every repository path and every link they name is there, and the metric
table of docs/instructors.md is the registry of simulator/metrics.py, row for row.

A command in a ``sh`` block is parsed whole, as a reader would paste it (its subcommand, its
options, their choices and types); one written inline in the text, where ``[...]`` and
placeholders stand for what the reader fills in, must name a real subcommand and real options.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import shlex
from functools import cache
from pathlib import Path

import pytest
from django.core.management import get_commands, load_command_class

from simulator import metrics
from simulator.cli import COMMANDS, build_parser
from simulator.cli import command_parser as subcommand_parser

ROOT = Path(__file__).resolve().parents[1]
GUIDES = ("README.md", "docs/README.md", "docs/instructors.md", "docs/station-setup.md",
          "docs/companies.md", "docs/developers.md", "docs/configuration.md")
# The top level of the repository: a path in the guides that starts with one of these must exist.
REPO_TOP = {path.name for path in ROOT.iterdir() if not path.name.startswith(".")} - {"var"}

PROGRAMS = {
    "simulator": re.compile(r"^(?:\S*/)?python(?:3(?:\.\d+)?)? -m simulator\b"),
    "manage.py": re.compile(r"^(?:python(?:3(?:\.\d+)?)? )?(?:\./)?manage\.py\b"),
}


def text(page: str) -> str:
    return (ROOT / page).read_text()


def fenced_commands(page: str) -> list[str]:
    """Each command line of the page's ``sh`` blocks, continuation lines joined, comments cut."""
    lines = []
    for block in re.findall(r"```sh\n(.*?)```", text(page), re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()
            if line:
                lines.append(line)
    return lines


def inline_code(page: str) -> list[str]:
    """The page's inline code spans, outside its fenced blocks (table pipes unescaped)."""
    prose = re.sub(r"```.*?```", "", text(page), flags=re.S)
    return [span.replace("\\|", "|") for span in re.findall(r"`([^`\n]+)`", prose)]


def shown_commands(page: str) -> tuple[list[list[str]], list[list[str]]]:
    """(whole commands, inline commands) of the page: each the program, then its arguments."""
    whole, inline = [], []
    for line in fenced_commands(page):
        for program, pattern in PROGRAMS.items():
            if match := pattern.match(line):
                whole.append([program, *shlex.split(line[match.end():])])
    for span in inline_code(page):
        for program, pattern in PROGRAMS.items():
            if (match := pattern.match(span)) and span[match.end():].strip():
                inline.append([program, *span[match.end():].split()])
    return whole, inline


@cache
def simulator_parser(path: tuple[str, ...]) -> argparse.ArgumentParser:
    """The parser of ``python -m simulator`` (empty path), of a subcommand, or of a subcommand's
    own subcommand, as :func:`simulator.cli.main` builds them."""
    if not path:
        return build_parser()
    name = path[0]
    assert name in COMMANDS, f"python -m simulator has no subcommand {name!r}"
    parser = subcommand_parser(name, exit_on_error=False)
    for sub in path[1:]:
        actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        assert actions and sub in actions[0].choices, f"python -m simulator {name} has no subcommand {sub!r}"
        parser = actions[0].choices[sub]
    return parser


@cache
def manage_parser(name: str) -> argparse.ArgumentParser:
    commands = get_commands()
    assert name in commands, f"manage.py has no command {name!r}"
    return load_command_class(commands[name], name).create_parser("manage.py", name)


def has_subcommands(parser: argparse.ArgumentParser) -> bool:
    return any(isinstance(action, argparse._SubParsersAction) for action in parser._actions)


def command_parser(program: str, args: list[str]) -> tuple[argparse.ArgumentParser, list[str]]:
    """The parser a command line reaches and the arguments left for it."""
    if program == "manage.py":
        assert args, "a bare manage.py names no command"
        return manage_parser(args[0]), args[1:]
    path: tuple[str, ...] = ()
    parser, rest = simulator_parser(path), list(args)
    while rest and has_subcommands(parser) and not rest[0].startswith("-"):
        path, rest = (*path, rest[0]), rest[1:]
        parser = simulator_parser(path)
    return parser, rest


def parse_error(parser: argparse.ArgumentParser, args: list[str]) -> str | None:
    """What the parser says about ``args``, or None when it takes them."""
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            parser.parse_args(args)
    except SystemExit as exit:
        return None if exit.code == 0 else stderr.getvalue().strip().splitlines()[-1]
    except argparse.ArgumentError as error:
        return str(error)
    return None


@pytest.mark.parametrize("page", GUIDES)
def test_every_command_in_a_block_parses(page):
    whole, _ = shown_commands(page)
    problems = []
    for program, *args in whole:
        parser, rest = command_parser(program, args)
        if (error := parse_error(parser, rest)) is not None:
            problems.append(f"{shlex.join(args)}: {error}")
    assert problems == [], f"{page}: commands the parsers refuse"


@pytest.mark.parametrize("page", GUIDES)
def test_every_inline_command_names_real_options(page):
    _, inline = shown_commands(page)
    problems = []
    for program, *args in inline:
        parser, rest = command_parser(program, args)
        known = {option for action in parser._actions for option in action.option_strings}
        for option in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", " ".join(rest)):
            if option not in known:
                problems.append(f"{' '.join(args)}: no option {option}")
    assert problems == [], f"{page}: inline commands with unknown options"


def test_the_guides_show_the_commands_of_each_reader():
    """The guides are worth checking: each shows the commands its reader runs."""
    shown = {page: {tuple(args[:2]) for _, *args in shown_commands(page)[0]} for page in GUIDES}
    assert {("station", "--server"), ("controls", "learn"), ("controls", "monitor"),
            ("practice", "--stereo")} <= shown["docs/station-setup.md"]
    assert {("export_records", "--organisation"), ("xapi_export", "--organisation")} <= shown["docs/companies.md"]
    assert {("run", "--scenario"), ("env", "build")} <= shown["docs/instructors.md"]
    assert {("run", "--scenario"), ("replay", "out/run/session.soelog")} <= shown["docs/developers.md"]


def test_a_wrong_command_would_be_caught():
    """The parsers the test uses refuse what a reader could not run."""
    parser, rest = command_parser("simulator", ["practice", "--stereo", "holographic"])
    assert "invalid choice" in parse_error(parser, rest)
    parser, rest = command_parser("simulator", ["station", "--server", "https://x", "--key-file", "k", "--no-such"])
    assert "unrecognized arguments" in parse_error(parser, rest)
    with pytest.raises(AssertionError, match="no subcommand 'sprayy'"):
        command_parser("simulator", ["sprayy"])
    with pytest.raises(AssertionError, match="no command 'export_recordz'"):
        command_parser("manage.py", ["export_recordz"])


def repository_paths(page: str) -> set[str]:
    """Paths in the page's inline code and commands that start at the repository's top level."""
    words = inline_code(page) + [word for line in fenced_commands(page) for word in shlex.split(line)]
    found = set()
    for word in words:
        word = word.removeprefix("./")
        if re.fullmatch(r"[\w.-]+(?:/[\w.@-]+)+/?", word) and word.split("/")[0] in REPO_TOP:
            found.add(word)
    return found


@pytest.mark.parametrize("page", GUIDES)
def test_every_repository_path_exists(page):
    missing = sorted(path for path in repository_paths(page) if not (ROOT / path).exists())
    assert missing == [], f"{page} names paths that are not in the repository"


def anchors(markdown: str) -> set[str]:
    """The heading anchors of a page, as GitHub makes them."""
    found = set()
    for heading in re.findall(r"^#{1,6} (.+)$", re.sub(r"```.*?```", "", markdown, flags=re.S), re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        found.add(slug)
    return found


@pytest.mark.parametrize("page", GUIDES)
def test_every_link_and_anchor_exists(page):
    problems = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text(page)):
        if re.match(r"[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        path = (ROOT / page).parent / file if file else ROOT / page
        if not path.exists():
            problems.append(f"{target}: no such file")
        elif anchor and anchor not in anchors(path.read_text()):
            problems.append(f"{target}: no heading #{anchor}")
    assert problems == [], f"{page}: broken links"


def test_every_guide_is_in_the_index():
    index = text("docs/README.md")
    for page in GUIDES[2:]:
        assert f"]({Path(page).name})" in index, f"{page} is not linked from docs/README.md"


def metric_rows() -> dict[str, list[str]]:
    """The metric table of docs/instructors.md: name -> its cells."""
    rows = {}
    for line in text("docs/instructors.md").splitlines():
        if match := re.match(r"\| `([a-z0-9_]+)` \|(.*)\|$", line):
            cells = [cell.strip() for cell in match.group(2).split(" | ")]
            if len(cells) == 6:
                rows[match.group(1)] = cells
    return rows


def test_the_metric_table_is_the_registry():
    rows = metric_rows()
    assert list(rows) == list(metrics.names()), "the table lists the registry's metrics, in its order"
    for metric in metrics.METRICS:
        unit, better, per_region, running, meaning, measured = rows[metric.name]
        assert unit == metric.unit, metric.name
        assert better == metric.better, metric.name
        assert per_region == ("yes" if metric.per_region else "no"), metric.name
        assert running == ("yes" if metric.monotone else "no"), metric.name
        assert meaning == metric.description, metric.name
        assert measured, f"{metric.name}: how it is measured is not said"
