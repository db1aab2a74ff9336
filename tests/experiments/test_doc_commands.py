"""Every ``gepjax ...`` command that the README and the docs give parses
with the ``gepjax`` command's own argument parser, and the configs and
results folders it names exist.

A command the docs give but the tool refuses is the first thing a new user
meets; parsing (not running) keeps the check cheap while still catching a
renamed subcommand, a dropped flag or a missing argument.  The commands are
those of fenced shell blocks (``bash``, ``sh``, ``shell``, ``console``;
continued lines joined, ``&&``/``|``/``;`` chains split, comments dropped),
and inline ``gepjax ...`` spans that name at least one argument and no
placeholder (``RESULTS_DIR``, ``<tmp>``, ``[--json FILE]``), unless they
end with an option that takes a value (prose naming a flag).
docs/reliability.md is left out: its table lists commands that must fail.
"""

from __future__ import annotations

import pathlib
import re
import shlex

import pytest

from gepjax.experiments import cli

ROOT = pathlib.Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
SKIP = {ROOT / "docs" / "reliability.md"}
_FENCE = re.compile(r"^```(?:bash|sh|shell|console)[ \t]*\n(.*?)^```", re.S | re.M)
_INLINE = re.compile(r"`((?:\.venv/bin/)?gepjax [^`]+)`")
_PLACEHOLDER = re.compile(r"<[^>]*>|\[|\]|\b[A-Z][A-Z_]{2,}\b")
_OPERATORS = {"&&", "||", ";", "|", "&"}
# Paths the repository holds (a command's own output folders are not checked).
_CHECKED = ("configs/", "docs/results/")


def _argvs(line: str) -> list[list[str]]:
    """The argument lists of every ``gepjax`` command of one shell line."""
    lex = shlex.shlex(line, posix=True, punctuation_chars=True)
    lex.whitespace_split, lex.commenters = True, "#"
    words, out, current = list(lex), [], []
    for w in words + [";"]:
        if w in _OPERATORS or set(w) <= set("&|;"):
            if current:
                out.append(current)
            current = []
        else:
            current.append(w)
    argvs = []
    for cmd in out:
        if cmd[0] == "$":
            cmd = cmd[1:]
        if cmd and re.fullmatch(r"(?:\S*/)?gepjax", cmd[0]):
            argvs.append(cmd[1:])
        elif len(cmd) > 2 and cmd[0].endswith(("python", "python3")) and cmd[1:3] == ["-m", "gepjax.experiments.cli"]:
            argvs.append(cmd[3:])
    return argvs


def _commands():
    """(where, argv) of each command of the docs."""
    found = []
    for doc in DOCS:
        if doc in SKIP:
            continue
        text, rel = doc.read_text(encoding="utf-8"), doc.relative_to(ROOT).as_posix()
        for block in _FENCE.finditer(text):
            line_no = text.count("\n", 0, block.start(1)) + 1
            pending, start = "", line_no
            for k, line in enumerate(block.group(1).splitlines()):
                if not pending:
                    start = line_no + k
                if line.rstrip().endswith("\\"):
                    pending += line.rstrip()[:-1] + " "
                    continue
                found += [(f"{rel}:{start}", argv) for argv in _argvs(pending + line)]
                pending = ""
        for m in _INLINE.finditer(text):
            span = m.group(1)
            words = span.split()
            if len(words) > 2 and not _PLACEHOLDER.search(span) and not _names_a_flag(words[1:]):
                found += [(f"{rel}:{text.count(chr(10), 0, m.start()) + 1}", argv) for argv in _argvs(span)]
    return found


def _names_a_flag(argv: list[str]) -> bool:
    """Whether an inline span names an option in prose (``gepjax evaluate
    --room``): it ends with an option that takes a value."""
    sub = cli.build_parser()._subparsers._group_actions[0].choices.get(argv[0])
    action = sub._option_string_actions.get(argv[-1]) if sub is not None else None
    return action is not None and action.nargs != 0


COMMANDS = _commands()


def test_the_docs_give_commands():
    # The README's first command runs a sweep: a parser that finds none has broken.
    assert any(w.startswith("README.md") and argv[:1] == ["sweep"] for w, argv in COMMANDS), COMMANDS
    assert {argv[0] for _, argv in COMMANDS} >= {"sweep", "run", "report", "export", "evaluate", "bench", "demo"}


def test_a_continued_line_and_a_chain_are_read_whole():
    assert _argvs("gepjax sweep a.toml --set runs=2 && gepjax report results/a  # note") == [
        ["sweep", "a.toml", "--set", "runs=2"],
        ["report", "results/a"],
    ]
    assert _argvs("$ .venv/bin/gepjax demo | head") == [["demo"]]
    assert _argvs("python -m gepjax.experiments.cli run x.toml") == [["run", "x.toml"]]


@pytest.mark.parametrize("where,argv", COMMANDS, ids=[w for w, _ in COMMANDS])
def test_documented_command_parses(where, argv):
    shown = f"{where}: gepjax {shlex.join(argv)}"
    parser = cli.build_parser()
    try:
        cli._check_set_words(argv)
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help exits 0; anything else is a refusal
        assert e.code == 0, shown
        return
    except cli.UserError as e:
        pytest.fail(f"{shown}: {e}")
    for name in ("config", "results_dir", "controller"):
        value = getattr(args, name, None)
        if isinstance(value, str) and value.startswith(_CHECKED):
            assert (ROOT / value).exists(), f"{shown}: {value} is not in the repository"
