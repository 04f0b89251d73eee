"""Every shell command of the README and the docs (their ```bash blocks) runs up to the point
where its work would start: the script, command or make target it names exists and takes the
arguments given, env ids and settings included. The work itself (minutes to hours at the paper's
scale) is not done here; each script's ``--quick`` mode is run by its own test, and ``.ci/run``
does the install and ``make test``."""

from __future__ import annotations

import argparse
import contextlib
import inspect
import io
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from env_helpers import load_script
from test_docs_snippets import ROOT, blocks, pages

from sb3_hiddenparam.pipeline import cli


class Reached(Exception):
    """Raised where a command's work would start: everything before it ran."""


def commands() -> list[tuple[str, list[str]]]:
    """``(page:line, argv)`` of every command line of a ```bash block."""
    found = []
    for page in pages():
        for language, code, line in blocks(page):
            if language != "bash":
                continue
            for offset, text in enumerate(code.splitlines()):
                argv = shlex.split(text, comments=True)
                if argv:
                    found.append((f"{page.relative_to(ROOT)}:{line + 1 + offset}", argv))
    return found


COMMANDS = commands()


def _in_tmp(argv: list[str], tmp: Path) -> list[str]:
    """``argv`` with the ``runs/...`` folders moved under ``tmp`` (nothing lands in the
    checkout); the run folder ``explain`` reads is made, empty, and the file ``--data``
    reads, a quick collection."""
    moved = [str(tmp / arg) if arg.startswith("runs/") else arg for arg in argv]
    if "explain" in moved:
        Path(moved[moved.index("explain") + 1]).mkdir(parents=True, exist_ok=True)
    if "--data" in moved:
        from sb3_hiddenparam.pipeline import datasets, default_config

        path = Path(moved[moved.index("--data") + 1])
        path.parent.mkdir(parents=True, exist_ok=True)
        datasets.save_collection(default_config("HP-MountainCar-v0", quick=True), path)
    return moved


def _hp_analyze(args: list[str], monkeypatch) -> None:
    """``hp-analyze ARGS`` until it would run, collect, explain, count or sweep."""

    def reached(*_args, **_kwargs):
        raise Reached

    from sb3_hiddenparam.pipeline import count_runs, datasets, explain, run, sweep

    monkeypatch.setattr(run, "run_pipeline", reached)
    monkeypatch.setattr(sweep, "run_sweep", reached)
    monkeypatch.setattr(datasets, "save_collection", reached)
    monkeypatch.setattr(explain, "explain_run", reached)
    monkeypatch.setattr(count_runs, "count_configurations", reached)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(Reached):
        try:
            cli.main(args)
        except SystemExit as exit_info:
            pytest.fail(f"hp-analyze {shlex.join(args)} exited {exit_info.code}: {err.getvalue()}")


def _script(path: str, args: list[str], monkeypatch) -> None:
    """``python PATH ARGS`` until its arguments are parsed and checked: by the script's own
    ``parse_args(argv)`` where it has one, else by its parser; a script without options takes
    none."""
    assert (ROOT / path).is_file(), f"{path} does not exist"
    module = load_script(path)
    main = getattr(module, "parse_args", module.main)
    original = argparse.ArgumentParser.parse_args

    def parse_then_stop(self, argv=None, namespace=None):
        original(self, argv, namespace)
        raise Reached

    if main is module.main:  # stop where its work starts; a parse_args function returns
        monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_then_stop)
    monkeypatch.setattr(sys, "argv", [path, *args])
    takes_argv = "argv" in inspect.signature(main).parameters
    if not takes_argv and "parse_args" not in inspect.getsource(module):
        assert not args, f"{path} takes no arguments, the docs give {args}"
        return
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.suppress(Reached):
        try:
            main(args) if takes_argv else main()
        except SystemExit as exit_info:
            pytest.fail(f"{path} {shlex.join(args)} exited {exit_info.code}: {err.getvalue()}")


@pytest.mark.parametrize(("where", "argv"), COMMANDS, ids=[where for where, _ in COMMANDS])
def test_every_command_runs_until_its_work(where, argv, tmp_path, monkeypatch):
    program, *args = _in_tmp(argv, tmp_path)
    program = program.removeprefix(".venv/bin/")
    if program == "make":
        done = subprocess.run(["make", "-n", *args], cwd=ROOT, capture_output=True, text=True)
        assert done.returncode == 0, f"{where}: make -n {shlex.join(args)}: {done.stderr}"
    elif program == "pip":
        assert args[:2] == ["install", "-e"] and args[2] == ".", where  # what .ci/run does
    elif program == "hp-analyze":
        _hp_analyze(args, monkeypatch)
    elif program == "python" and args[:2] == ["-m", "sb3_hiddenparam"]:
        _hp_analyze(args[2:], monkeypatch)
    elif program == "python":
        _script(args[0], args[1:], monkeypatch)
    else:
        pytest.fail(f"{where}: a command this test does not know: {shlex.join(argv)}")


def test_the_docs_have_commands():
    programs = {argv[0].removeprefix(".venv/bin/") for _, argv in COMMANDS}
    assert {"make", "hp-analyze", "python"} <= programs
