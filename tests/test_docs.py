"""The documentation runs: docs/your_own_robot.md's python blocks in order in one namespace,
its `sh` blocks through the command line, and the README's own-robot example — in a fresh
folder, as a newcomer would (issue 20)."""

import os
import re
import shlex

import pytest

from contactsos import cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _blocks(path, language):
    with open(os.path.join(ROOT, path), encoding="utf-8") as fh:
        text = fh.read()
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


def _run_sh(block):
    for line in block.splitlines():
        line = line.split("#")[0].strip()
        if line:
            argv = shlex.split(line)
            assert argv[0] == "contactsos"
            assert cli.main(argv[1:]) == 0, line


def test_your_own_robot_walk_through_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    python, shell = (
        _blocks("docs/your_own_robot.md", "python"),
        _blocks("docs/your_own_robot.md", "sh"),
    )
    assert len(python) >= 5 and len(shell) >= 1
    namespace = {}
    for k, block in enumerate(python):
        exec(compile(block, f"your_own_robot.md block {k}", "exec"), namespace)
        if k == 3:  # after saving: the command line on the file
            for sh in shell:
                _run_sh(sh)
    assert (tmp_path / "report" / "my_box_report.md").exists()


@pytest.mark.slow  # the walk-through above runs the same calls on the same box
def test_the_readme_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (block,) = [
        b for b in _blocks("README.md", "python") if "from_multibody" in b or "ContactSystem(" in b
    ][:1]
    assert len(block.strip().splitlines()) <= 25
    exec(compile(block, "README example", "exec"), {})


@pytest.mark.parametrize("doc", ["README.md", "docs/your_own_robot.md"])
def test_documented_commands_name_real_subcommands(doc):
    commands = set(cli.build_parser()._subparsers._group_actions[0].choices)
    for block in _blocks(doc, "sh") + _blocks(doc, "text"):
        for line in block.splitlines():
            words = line.split()
            if words[:1] == ["contactsos"] and len(words) > 1:
                assert words[1] in commands, line
