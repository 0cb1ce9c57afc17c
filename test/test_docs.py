"""The README and the guides in docs/ point at what exists and show commands
the package accepts.

* Every relative link (and image) in README.md and docs/*.md names a file of
  the repository, and its ``#anchor``, if any, a heading of that file
  (GitHub's heading ids).
* Every command in a ```bash / ```sh block that starts with one of the
  package's console scripts (setup.py's ``TOOLS`` and ``NODES``, also as
  ``ros2 run unicycle_control ...``) or with ``scripts/...`` names a command
  that exists, and uses only long options its ``--help`` lists (each tool's
  help runs once, all at once in parallel; nothing else runs). A node's
  ``--ros-args -p NAME:=VALUE`` names a parameter of that node, and a
  ``ros2 launch unicycle_control FILE`` argument is one the launch file
  declares.
"""
from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import pytest

from unicycle_control import params as P
from unicycle_control.tools import launch_plan

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BIN = Path(sys.executable).parent


def _setup_names() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """setup.py's NODES and TOOLS, read from its text (setup.py runs setup() on import)."""
    text = (ROOT / "setup.py").read_text()
    nodes = re.search(r"^NODES = \((.*?)\)", text, re.M | re.S).group(1)
    tools = re.search(r"^TOOLS = \{(.*?)\}", text, re.M | re.S).group(1)
    return (tuple(re.findall(r'"([^"]+)"', nodes)),
            tuple(re.findall(r'"([^"]+)":', tools)))


NODES, TOOLS = _setup_names()
SCRIPTS = {f"scripts/{p.name}" for p in (ROOT / "scripts").iterdir() if not p.name.startswith("_")}
# What each script passes its arguments to (scripts/run-experiment: unicycle-run; run-tests: pytest,
# whose options are not checked here).
SCRIPT_TOOL = {"scripts/run-experiment": "unicycle-run"}
SUBCOMMAND_TOOLS = {"unicycle-bag"}
LAUNCH_ARGUMENTS = {"tracking.launch.py": launch_plan.ARGUMENTS, "robot.launch.py": launch_plan.ROBOT_ARGUMENTS}
# rclpy's own parameters, which every node has.
NODE_BUILTIN_PARAMS = {"use_sim_time"}


# ---------------------------------------------------------------- Markdown

_FENCE = re.compile(r"^(\s*)```(\w*)\s*$")


def _split_fences(text: str) -> tuple[str, list[tuple[str, str]]]:
    """The text outside fenced blocks, and each fenced block as (language, body)."""
    prose, blocks, lang, body, indent = [], [], None, [], ""
    for line in text.splitlines():
        m = _FENCE.match(line)
        if lang is None and m:
            lang, body, indent = m.group(2), [], m.group(1)
        elif lang is not None and line.strip() == "```":
            blocks.append((lang, "\n".join(body)))
            lang = None
        elif lang is not None:
            body.append(line[len(indent):] if line.startswith(indent) else line.lstrip())
        else:
            prose.append(line)
    return "\n".join(prose), blocks


def _slug(heading: str) -> str:
    """GitHub's id of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


@lru_cache(maxsize=None)
def _anchors(path: Path) -> frozenset[str]:
    prose, _ = _split_fences(path.read_text())
    seen: dict[str, int] = {}
    out = set()
    for line in prose.splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        slug = _slug(m.group(1))
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return frozenset(out)


_LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def _links(path: Path) -> list[str]:
    prose, _ = _split_fences(path.read_text())
    prose = re.sub(r"`[^`\n]*`", "", prose)  # inline code is not a link
    return _LINK.findall(prose)


def _doc_id(path: Path) -> str:
    return str(path.relative_to(ROOT))


@pytest.mark.parametrize("doc", DOCS, ids=_doc_id)
def test_every_relative_link_resolves(doc):
    broken = []
    for target in _links(doc):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto:
            continue
        file, _, anchor = target.partition("#")
        dest = (doc.parent / file).resolve() if file else doc
        if not dest.exists():
            broken.append(f"{target}: no file {dest.relative_to(ROOT) if dest.is_relative_to(ROOT) else dest}")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            broken.append(f"{target}: no heading with id #{anchor} in {dest.relative_to(ROOT)}")
    assert not broken, f"{_doc_id(doc)}: broken links:\n  " + "\n  ".join(broken)


# ---------------------------------------------------------------- commands

def _commands(body: str) -> list[list[str]]:
    """The simple commands of a shell block: lines joined at backslashes, comments dropped,
    split at ;, &&, ||, | and &."""
    text = re.sub(r"\\\n", " ", body)
    out = []
    for line in text.splitlines():
        lexer = shlex.shlex(line, posix=True, punctuation_chars=";&|")
        lexer.whitespace_split = True
        lexer.commenters = "#"
        try:
            tokens = list(lexer)
        except ValueError:  # an unbalanced quote: not a command line
            continue
        cmd: list[str] = []
        for tok in tokens:
            if tok and set(tok) <= set(";&|"):
                if cmd:
                    out.append(cmd)
                cmd = []
            else:
                cmd.append(tok)
        if cmd:
            out.append(cmd)
    return out


def _package_command(cmd: list[str]) -> tuple[str, list[str]] | None:
    """(the package's command, its arguments) if cmd runs one, else None."""
    while cmd and re.match(r"^[A-Z_][A-Z0-9_]*=", cmd[0]):  # VAR=value prefixes
        cmd = cmd[1:]
    if cmd[:3] == ["ros2", "run", "unicycle_control"] and len(cmd) > 3:
        cmd = cmd[3:]
    elif cmd[:3] == ["ros2", "launch", "unicycle_control"] and len(cmd) > 3:
        return "ros2 launch", cmd[3:]
    if not cmd:
        return None
    name = cmd[0].removeprefix(".venv/bin/")
    if name in NODES or name in TOOLS or name in SCRIPTS:
        return name, cmd[1:]
    return None


def _doc_commands() -> list[tuple[str, str, list[str]]]:
    """(where, command, arguments) of every package command in the docs' shell blocks."""
    found = []
    for doc in DOCS:
        _, blocks = _split_fences(doc.read_text())
        for lang, body in blocks:
            if lang not in ("bash", "sh", "shell"):
                continue
            for cmd in _commands(body):
                hit = _package_command(cmd)
                if hit:
                    found.append((_doc_id(doc), *hit))
    return found


COMMANDS = _doc_commands()


def _long_options(args: list[str]) -> list[str]:
    return [a.split("=", 1)[0] for a in args if a.startswith("--") and len(a) > 2]


def _help_key(name: str, args: list[str]) -> tuple[str, ...]:
    tool = SCRIPT_TOOL.get(name, name)
    if tool in SUBCOMMAND_TOOLS:
        sub = next((a for a in args if not a.startswith("-")), None)
        return (tool, sub) if sub else (tool,)
    return (tool,)


@pytest.fixture(scope="module")
def helps() -> dict[tuple[str, ...], tuple[int, str]]:
    """`<tool> [subcommand] --help` of every tool the docs use, run once each, all at once."""
    keys = sorted({_help_key(name, args) for _, name, args in COMMANDS if SCRIPT_TOOL.get(name, name) in TOOLS})
    env = dict(os.environ, COLUMNS="200")
    procs = {k: subprocess.Popen([str(BIN / k[0]), *k[1:], "--help"], stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True, env=env, cwd=ROOT) for k in keys}
    out = {}
    for k, proc in procs.items():
        text, _ = proc.communicate(timeout=120)
        out[k] = (proc.returncode, text)
    return out


def test_the_docs_show_commands_of_the_package():
    used = {name for _, name, _ in COMMANDS}
    assert {"unicycle-sim", "unicycle-run", "unicycle-identify", "kinematic_controller"} <= used, used


def test_every_script_named_in_the_docs_exists():
    for where, name, _ in COMMANDS:
        if name.startswith("scripts/"):
            assert (ROOT / name).is_file(), f"{where}: {name} does not exist"


def test_every_long_option_of_a_tool_in_the_docs_is_in_its_help(helps):
    bad = []
    for where, name, args in COMMANDS:
        tool = SCRIPT_TOOL.get(name, name)
        if tool not in TOOLS:
            continue
        code, text = helps[_help_key(name, args)]
        if code != 0:
            bad.append(f"{where}: {' '.join(_help_key(name, args))} --help exited {code}:\n{text}")
            continue
        listed = set(re.findall(r"--[a-z0-9][a-z0-9-]*", text))
        bad += [f"{where}: {name} {opt} is not in `{tool} --help`" for opt in _long_options(args)
                if opt not in listed]
    assert not bad, "\n".join(bad)


ROS_ARGS_FLAGS = {"-p", "--param", "-r", "--remap", "--params-file", "--log-level", "-e", "--enclave"}


def test_every_node_parameter_and_ros_argument_in_the_docs_exists():
    bad = []
    for where, name, args in COMMANDS:
        if name not in NODES:
            continue
        if "--ros-args" not in args:
            bad.append(f"{where}: {name} {' '.join(args)}: a node takes its arguments after --ros-args")
            continue
        known = {s.name for s in P.NODE_PARAMS[name]} | NODE_BUILTIN_PARAMS
        ros = args[args.index("--ros-args") + 1:]
        for flag, value in zip(ros, ros[1:] + [""]):
            if flag.startswith("-") and flag not in ROS_ARGS_FLAGS:
                bad.append(f"{where}: {name}: {flag} is no ROS argument")
            if flag in ("-p", "--param"):
                param = value.split(":=", 1)[0]
                if param not in known:
                    bad.append(f"{where}: {name} has no parameter {param!r}")
    assert not bad, "\n".join(bad)


def test_every_launch_argument_in_the_docs_is_declared():
    bad = []
    for where, name, args in COMMANDS:
        if name != "ros2 launch":
            continue
        file, rest = args[0], args[1:]
        if not (ROOT / "launch" / file).is_file():
            bad.append(f"{where}: no launch/{file}")
            continue
        declared = {a.name for a in LAUNCH_ARGUMENTS[file]}
        for arg in rest:
            if ":=" in arg and arg.split(":=", 1)[0] not in declared:
                bad.append(f"{where}: {file} declares no argument {arg.split(':=', 1)[0]!r}")
    assert not bad, "\n".join(bad)


def test_the_workspace_guide_lists_every_tracking_launch_argument():
    """ros2 launch --show-args prints the declared arguments; the guide's list of them must be the same."""
    text = (ROOT / "docs" / "workspace.md").read_text()
    listed = re.search(r"Arguments: (`[^.]*`)\.", text)
    assert listed, "docs/workspace.md: no 'Arguments: `...`.' list for tracking.launch.py"
    assert re.findall(r"`(\w+)`", listed.group(1)) == [a.name for a in launch_plan.ARGUMENTS]
