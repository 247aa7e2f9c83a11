"""The book (jupyter-book 1.x over the notebooks, API and world pages) builds without a warning,
works offline, and its code runs.

The build uses the notebooks' committed outputs (nothing is executed), into a temporary
folder: ``book/`` is only read. The browser check runs where Chromium is installed.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

#: one pytest-xdist worker builds the book once (the module fixture) and runs every check on it
pytestmark = pytest.mark.xdist_group("book")

ROOT = Path(__file__).resolve().parents[1]
BUILD = ROOT / "scripts" / "build_book.py"
CHECK = ROOT / "scripts" / "check_book.py"
PLANNED_CHAPTERS = range(1, 12)


def _run(args: list[str], timeout: int) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=timeout)


def _tail(proc: subprocess.CompletedProcess, lines: int = 60) -> str:
    text = re.sub(r"\x1b\[[0-9;]*m", "", proc.stdout + proc.stderr)
    return "\n".join(text.splitlines()[-lines:])


@pytest.fixture(scope="module")
def built_book(tmp_path_factory) -> Path:
    """Build the book once for this module; return its ``_build`` folder."""
    try:
        import jupyter_book  # noqa: F401
    except ImportError:
        pytest.fail("jupyter-book is not installed: pip install -e '.[dev]'")
    stage = tmp_path_factory.mktemp("book") / "book"
    proc = _run([str(BUILD), "--stage", str(stage)], timeout=1200)
    assert proc.returncode == 0, f"the book build failed or warned:\n{_tail(proc)}"
    return stage / "_build"


def test_book_builds_every_page(built_book: Path) -> None:
    manifest = json.loads((built_book / "crm-book.json").read_text())
    html = built_book / "html"
    for page in manifest["pages"]:
        assert (html / f"{page}.html").is_file(), page
    chapters = sorted(p.stem for p in (ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
    assert manifest["chapters"] == [f"notebooks/{c}" for c in chapters]
    # the API reference documents the objects the paper's listings import
    for page, name in [("crm.crossproduct", "CrossProduct"), ("crm.automaton", "RewardMachine"),
                       ("crm.automaton", "CountingRewardMachine"), ("crm.label", "LabellingFunction"),
                       ("crm.agents.sb3", "CounterfactualDQN"),
                       ("crm.agents.sb3", "DispatchSubprocVecEnv")]:
        text = (html / "api" / f"{page}.html").read_text(encoding="utf-8")
        assert f'id="{page}.{name}"' in text, f"{page}.{name} is not documented"
    # the learner's pages are in the book, and every chapter links to them from under its title
    for page in ("run", "glossary", "troubleshooting", "deep_rl_primer"):
        assert page in manifest["pages"], page
    for chapter in manifest["chapters"]:
        text = (html / f"{chapter}.html").read_text(encoding="utf-8")
        assert 'href="../run.html"' in text, f"{chapter} does not link to the run-it page"
        # every picture opens at full size (an animation's frame is a player, not a picture)
        # (the theme's logos, such as the launch buttons', are not the chapter's pictures)
        images = [i for i in re.findall(r"<img\b[^>]*>", text)
                  if 'id="_anim_img' not in i and "_static/" not in i]
        linked = re.findall(r'<a class="crm-zoom[^>]*>\s*<img\b', text)
        assert len(linked) == len(images), f"{chapter}: {len(images) - len(linked)} unlinked"
    # math is rendered by a local MathJax
    assert (html / "_static" / "mathjax" / "tex-chtml.js").is_file()
    assert "mathjax/tex-chtml.js" in (html / "intro.html").read_text(encoding="utf-8")


def test_book_pages_in_chromium(built_book: Path, tmp_path: Path) -> None:
    sys.path.insert(0, str(CHECK.parent))
    try:
        from check_book import find_chromium
    finally:
        sys.path.pop(0)
    if find_chromium() is None:
        pytest.skip("Chromium is not installed (apt-get install chromium)")
    manifest = json.loads((built_book / "crm-book.json").read_text())
    pages = ["intro", "run", "glossary", "troubleshooting", "deep_rl_primer",
             *manifest["chapters"], "worlds/index", "worlds/office", "api/index",
             "api/crm.crossproduct", "migration"]
    proc = _run([str(CHECK), "--build", str(built_book), "--screenshots", str(tmp_path), *pages],
                timeout=600)
    assert proc.returncode == 0, f"pages with problems in Chromium:\n{_tail(proc)}"


def test_migration_page_examples_run() -> None:
    """Every ```python block of the migration page runs, in order, in one namespace."""
    text = (ROOT / "book" / "migration.md").read_text(encoding="utf-8")
    blocks = re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)
    assert len(blocks) >= 4
    namespace: dict = {"__name__": "migration_page"}
    for i, block in enumerate(blocks):
        exec(compile(block, f"book/migration.md (python block {i + 1})", "exec"), namespace)


def test_every_planned_chapter_is_in_the_book() -> None:
    numbers = {int(p.name[:2]) for p in (ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")}
    missing = [f"{n:02d}" for n in PLANNED_CHAPTERS if n not in numbers]
    assert not missing, f"notebooks/NN_*.ipynb missing for chapters {missing}"


def _import_build_book():
    sys.path.insert(0, str(BUILD.parent))
    try:
        import build_book
    finally:
        sys.path.pop(0)
    return build_book


def test_staged_notebooks_are_made_static(tmp_path: Path) -> None:
    """Progress bars go, other widgets become a note, CDN stylesheets are unlinked."""
    bb = _import_build_book()
    view = bb.WIDGET_MIME
    states = {"bar": {"model_name": "HBoxModel", "state": {"children": ["IPY_MODEL_p"]}},
              "p": {"model_name": "FloatProgressModel", "state": {}},
              "slider": {"model_name": "IntSliderModel", "state": {}}}
    anim = ['<link rel="stylesheet"\n',
            'href="https://maxcdn.bootstrapcdn.com/font-awesome/4.4.0/css/font-awesome.min.css">\n',
            '<div class="animation"><i class="fa fa-play"></i></div>\n']
    nb = {"cells": [{"cell_type": "code", "outputs": [
              {"output_type": "display_data", "data": {view: {"model_id": "bar"}}},
              {"output_type": "stream", "name": "stdout", "text": "trained\n"},
              {"output_type": "display_data", "data": {view: {"model_id": "slider"}}},
              {"output_type": "display_data", "data": {"text/html": anim}}]}],
          "metadata": {"widgets": {"application/vnd.jupyter.widget-state+json":
                                   {"state": states}}}}
    path = tmp_path / "nb.ipynb"
    path.write_text(json.dumps(nb))
    assert bb.make_static(path) == 3
    out = json.loads(path.read_text())
    outputs = out["cells"][0]["outputs"]
    assert [o["output_type"] for o in outputs] == ["stream", "display_data", "display_data"]
    assert "Interactive control" in outputs[1]["data"]["text/html"]
    html = outputs[2]["data"]["text/html"]
    assert "https://" not in html and '<i class="fa fa-play">' in html
    assert "widgets" not in out["metadata"]
