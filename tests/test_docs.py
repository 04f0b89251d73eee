"""The docs agree with the code: cited paths exist, the settings table is the code's, the
report-folder page lists what the pipeline writes, and the docs' generators and Sphinx
configuration load (the Sphinx build itself is ``make docs``)."""

from __future__ import annotations

import ast
import importlib.util
import inspect
import re
import runpy
import sys
from pathlib import Path

import pytest

from sb3_hiddenparam.pipeline import EXPLAIN_FILES, STATE_EFFECT_CHECK_FILES, STRUCTURE_FILES
from sb3_hiddenparam.pipeline.sweep import SWEEP_FILES

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: The Markdown files whose citations are checked (generated pages are not in git).
PAGES = [
    ROOT / "README.md",
    *sorted(DOCS.glob("*.md")),
    *sorted(DOCS.glob("guide/*.md")),
    *sorted(DOCS.glob("results/*.md")),
]
#: File names that the pipeline writes into a report folder (cited as outputs, not repo files).
REPORT_OUTPUTS = {
    "results.csv",
    "results_per_seed.csv",
    "probe_comparison.csv",
    "accuracy.png",
    "error.png",
    "estimation.png",
    "report.md",
    "config.json",
    "training_history.csv",
    "timings.csv",
    "baseline_world_model.safetensors",
    "time_invariant_world_model.safetensors",
    "embedder.safetensors",
    "report.html",
    "mlp_world_model_seed0.safetensors",
    "mlp_world_model_seed1.safetensors",
    "told_world_model.safetensors",
    *EXPLAIN_FILES,
    *STATE_EFFECT_CHECK_FILES,
    *STRUCTURE_FILES,
    *SWEEP_FILES,
}
#: Paths in other projects' repositories that the docs cite (e.g. "like Gymnasium's
#: `box2d/car_dynamics.py`"); add one here only if it is not meant to be a path of ours.
EXTERNAL = {"box2d/car_dynamics.py"}
#: Paths that commands create (ignored by git), so cited paths under them are outputs.
MADE_BY_COMMANDS = ("runs/", ".venv/", "docs/_build", "models/")
EXTENSIONS = ("md", "py", "cfg", "toml", "txt", "xml", "png", "csv", "json", "yml", "yaml", "sh")
PATH_TOKEN = re.compile(r"^[\w.\-/]+$")
FILE_NAME = re.compile(rf"^[\w.\-/]*\w\.({'|'.join(EXTENSIONS)})$")
BARE_FILE = re.compile(r"(?<![\w/.`-])([\w\-/]+\.(?:md|py|cfg|toml))(?![\w`])")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^(`{3,}|~{3,})(.*)$")
PATH_DIRECTIVES = ("{figure}", "{image}", "{include}", "{literalinclude}")


def _load_hp_docs():
    spec = importlib.util.spec_from_file_location("hp_docs", DOCS / "_ext" / "hp_docs.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("hp_docs", module)
    spec.loader.exec_module(module)
    return module


def _top_level_entries() -> set[str]:
    return {path.name for path in ROOT.iterdir()}


def citations(page: Path) -> list[tuple[int, str]]:
    """(line number, path) of every repository path the page cites: link targets, the path
    arguments of MyST figure/image/include directives, backticked paths and bare file names."""
    found: list[tuple[int, str]] = []
    fence = None
    top = _top_level_entries()
    for number, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
        match = FENCE.match(line.strip())
        if fence is not None:
            if match and match.group(1).startswith(fence) and not match.group(2).strip():
                fence = None
            continue
        if match:
            fence = match.group(1)
            info = match.group(2).strip().split()
            if info and info[0] in PATH_DIRECTIVES and len(info) > 1:
                found.append((number, info[1]))
            continue
        for target in LINK.findall(line):
            if not re.match(r"^(https?:|mailto:|#)", target):
                found.append((number, target.split("#")[0]))
        text = LINK.sub("", line)
        for span in re.findall(r"`([^`]+)`", text):
            if not PATH_TOKEN.match(span) or span.startswith("-"):
                continue
            if FILE_NAME.match(span) or ("/" in span and span.split("/")[0] in top):
                found.append((number, span))
        for name in BARE_FILE.findall(re.sub(r"`[^`]*`", "", text)):
            found.append((number, name))
    return found


def _exists(page: Path, cited: str) -> bool:
    path = cited.rstrip("/")
    return (page.parent / path).exists() or (ROOT / path).exists()


def _is_output(cited: str) -> bool:
    return Path(cited).name in REPORT_OUTPUTS or cited.startswith(MADE_BY_COMMANDS)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_cited_paths_exist(page):
    missing = [
        f"{page.relative_to(ROOT)}:{number}: {cited}"
        for number, cited in citations(page)
        if not _is_output(cited) and cited not in EXTERNAL and not _exists(page, cited)
    ]
    assert not missing, "the docs cite paths that are not in the repository:\n" + "\n".join(missing)


def test_citation_finder_sees_every_form(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "See [a](gone/a.md), `gone/b.py` and gone_c.md; `results.csv` is an output.\n"
        "```{figure} _static/gone.png\n:alt: x\n```\n"
        "```bash\nls not/cited.md\n```\n"
    )
    assert [cited for _, cited in citations(page)] == [
        "gone/a.md",
        "gone/b.py",
        "results.csv",
        "gone_c.md",
        "_static/gone.png",
    ]


def test_conf_imports():
    saved = list(sys.path)
    try:
        conf = runpy.run_path(str(DOCS / "conf.py"))
    finally:
        sys.path[:] = saved
    assert conf["html_theme"] == "furo"
    assert {"myst_parser", "sphinx.ext.autodoc", "hp_docs"} <= set(conf["extensions"])
    assert conf["release"]


def _tables(page: Path, first_header: str) -> list[list[list[str]]]:
    """The Markdown tables of ``page`` whose first header cell is ``first_header``, as rows of
    cells (header row included, separator row left out)."""
    tables, current = [], None
    for line in [*page.read_text(encoding="utf-8").splitlines(), ""]:
        if line.startswith("|"):
            cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
            if current is None:
                current = [cells]
            elif not set("".join(cells)) <= set("-: "):
                current.append(cells)
        else:
            if current and current[0][0] == first_header:
                tables.append(current)
            current = None
    return tables


def _literals(cell: str) -> tuple:
    return ast.literal_eval(f"({cell},)")


def test_settings_table_is_the_code():
    from sb3_hiddenparam.pipeline import default_config

    tables = _tables(DOCS / "guide" / "pipeline.md", "setting")
    assert tables, "docs/guide/pipeline.md has no settings table"
    checked = 0
    for table in tables:
        env_ids = [cell for cell in table[0][1:] if cell.startswith("HP-")]
        for row in table[1:]:
            names = re.findall(r"`(\w+)`", row[0])
            for column, env_id in enumerate(env_ids, 1):
                config = default_config(env_id)
                values = _literals(row[column])
                assert len(values) == len(names), row
                for name, value in zip(names, values, strict=True):
                    assert hasattr(config, name), (
                        f"docs/guide/pipeline.md's settings table names `{name}`, "
                        "which PipelineConfig does not have"
                    )
                    actual = getattr(config, name)
                    actual = tuple(actual) if isinstance(actual, list) else actual
                    assert actual == value, f"{env_id} {name}: docs say {value!r}, code {actual!r}"
                    checked += 1
    assert checked >= 3 * 15


def test_constructor_defaults_table_is_the_code():
    import sb3_hiddenparam

    tables = _tables(DOCS / "guide" / "pipeline.md", "constructor default")
    assert tables
    for row in tables[0][1:]:
        cls_name, param = re.fullmatch(r"`(\w+)\.(\w+)`", row[0]).groups()
        default = inspect.signature(getattr(sb3_hiddenparam, cls_name)).parameters[param].default
        (value,) = _literals(row[1])
        assert tuple(default) == value if isinstance(value, tuple) else default == value, row


def test_report_page_lists_every_file_the_pipeline_writes(quick_run):
    written = set()
    for path in quick_run.iterdir():
        if path.is_dir():
            written.add(f"{path.name}/")
            written.update(f"{path.name}/{inner.name}" for inner in path.iterdir())
        else:
            written.add(path.name)
    (table,) = _tables(DOCS / "guide" / "report.md", "file")
    documented = set()
    for row in table[1:]:
        names = re.findall(r"`([^`]+)`", row[0])
        documented.update(names)
        for folder in (name for name in names if name.endswith("/")):
            inner = re.findall(r"`(\w+\.\w+)`", row[1])
            documented.update(folder + name for name in inner)
    assert written - documented == set(), "docs/guide/report.md does not list these files"
    # the other figure names: a continuous parameter's, several parameters' (not this run's),
    # and the comparison of the probes and the gains that a run with several parameters writes
    others = {
        "error.png",
        "estimation.png",
        "maps_<parameter>.png",
        "probe_comparison.csv",
        "parameter_gains.csv",
        "models/told_world_model_<name>.safetensors",
    }
    assert documented - written <= others, "docs/guide/report.md lists files not written"


def test_env_pages_cover_every_registered_env(tmp_path):
    hp_docs = _load_hp_docs()
    entries = hp_docs.registered_envs()
    assert {entry.env_id for entry in entries} >= {"HP-MountainCar-v0", "HP-Pusher-v0", "HP-UAV-v0"}
    (tmp_path / "_static").mkdir()
    frame = tmp_path / "_static" / f"render_{entries[0].env_id}.png"
    frame.write_bytes(b"")
    for entry in entries:
        page = hp_docs.env_page(entry, tmp_path / "_static")
        assert page.splitlines()[2] == f"# {entry.env_id}"
        assert inspect.getdoc(entry.cls) in page  # the docstring, as Markdown
        assert ("```{figure} ../_static/" in page) == (entry is entries[0])


def test_api_pages_cover_every_public_module():
    hp_docs = _load_hp_docs()
    modules = [name for package in hp_docs.PACKAGES for name in hp_docs.public_modules(package)]
    assert {"sb3_hiddenparam.models.recurrent", "gym_hp_envs.core.prior"} <= set(modules)
    assert not [name for name in modules if "._" in name]
    index = hp_docs.api_index(modules)
    for name in modules:
        assert f"   {name}\n" in index
        assert f".. automodule:: {name}" in hp_docs.api_page(name, [])


def test_pipeline_page_names_every_run_option():
    import argparse

    from sb3_hiddenparam.pipeline.cli import build_parser

    (run,) = (
        action.choices["run"]
        for action in build_parser()._actions
        if isinstance(action, argparse._SubParsersAction)
    )
    options = {s for action in run._actions for s in action.option_strings if s.startswith("--")}
    text = (DOCS / "guide" / "pipeline.md").read_text(encoding="utf-8")
    missing = sorted(option for option in options - {"--help"} if option not in text)
    assert not missing, f"docs/guide/pipeline.md does not mention hp-analyze run {missing}"
