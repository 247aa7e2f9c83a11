"""Every tutorial notebook is committed in a good state: valid, executed in order, no errors.

Running the notebooks themselves is nbmake's job (``pytest --nbmake notebooks/``); these checks
are cheap and catch a notebook that was saved half-run, with an error, or without outputs.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

NOTEBOOKS_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))


def _source(cell: dict) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def _load(path: Path) -> dict:
    with path.open(encoding="utf-8") as f:
        return json.load(f)


def test_there_are_notebooks():
    assert NOTEBOOKS, f"no notebooks found in {NOTEBOOKS_DIR}"


def test_notebook_names_are_numbered():
    for path in NOTEBOOKS:
        assert re.fullmatch(r"\d\d_[a-z0-9_]+\.ipynb", path.name), (
            f"{path.name}: name notebooks NN_words.ipynb so that the reading order is the sort order"
        )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_valid_json_and_nbformat(path):
    nb = _load(path)
    assert nb.get("nbformat") == 4, f"{path.name}: nbformat {nb.get('nbformat')}, expected 4"
    assert isinstance(nb.get("cells"), list) and nb["cells"], f"{path.name}: no cells"
    nbformat = pytest.importorskip("nbformat")
    nbformat.validate(nbformat.reads(path.read_text(encoding="utf-8"), as_version=4))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_kernelspec_is_python3(path):
    kernelspec = _load(path).get("metadata", {}).get("kernelspec", {})
    assert kernelspec.get("name") == "python3", (
        f"{path.name}: kernelspec name {kernelspec.get('name')!r}; it must be 'python3' (the "
        "kernel nbmake and fresh installs have)"
    )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_executed_in_order_without_errors(path):
    code = [c for c in _load(path)["cells"] if c["cell_type"] == "code"]
    assert code, f"{path.name}: no code cells"
    counts = [c.get("execution_count") for c in code]
    for i, cell in enumerate(code):
        first = _source(cell).strip().splitlines()[:1]
        where = f"{path.name}, code cell {i + 1} ({first[0][:50] if first else 'empty'!r})"
        assert _source(cell).strip(), f"{where}: empty code cell; remove it"
        assert cell.get("execution_count") is not None, (
            f"{where}: not executed; save the notebook with its outputs (jupyter nbconvert "
            "--to notebook --execute --inplace)"
        )
        for out in cell.get("outputs", []):
            assert out.get("output_type") != "error", (
                f"{where}: saved with an error output: {out.get('ename')}: {out.get('evalue')}"
            )
    assert counts == list(range(1, len(code) + 1)), (
        f"{path.name}: execution counts {counts} are not 1..{len(code)}; re-run it top to bottom "
        "from a fresh kernel"
    )
    assert any(c.get("outputs") for c in code), f"{path.name}: no outputs committed"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_no_deprecated_spelling_in_the_outputs(path):
    # a chapter teaches the current API: crm's DeprecationWarnings (crm/_compat.py) must not show
    for i, cell in enumerate(c for c in _load(path)["cells"] if c["cell_type"] == "code"):
        for out in cell.get("outputs", []):
            text = _source({"source": out.get("text", "")})
            assert "is deprecated and will be removed in crm" not in text, (
                f"{path.name}, code cell {i + 1} calls a deprecated spelling: {text.strip()[:300]}"
            )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_title_first_and_exercises_section(path):
    cells = _load(path)["cells"]
    first = cells[0]
    assert first["cell_type"] == "markdown", f"{path.name}: the first cell must be a markdown title"
    assert re.match(r"#\s+\S", _source(first).lstrip()), (
        f"{path.name}: the first cell must start with a '# Title' heading"
    )
    headings = [
        line.strip()
        for c in cells
        if c["cell_type"] == "markdown"
        for line in _source(c).splitlines()
        if line.lstrip().startswith("#")
    ]
    assert any(re.match(r"#{1,3}\s+Exercises\b", h) for h in headings), (
        f"{path.name}: no '## Exercises' section"
    )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_estimated_time_and_further_reading(path):
    """Each chapter says how long it takes (under its title) and ends with further reading."""
    cells = _load(path)["cells"]
    assert re.search(r"\bTime\b\W*\s*about", _source(cells[0])), (
        f"{path.name}: the first cell must give an estimated time ('Time: about N minutes')"
    )
    readings = [c for c in cells if c["cell_type"] == "markdown"
                and re.match(r"##\s+Further reading\b", _source(c).lstrip())]
    assert len(readings) == 1, f"{path.name}: no '## Further reading' cell"
    assert _source(readings[0]).count("\n* ") >= 2, f"{path.name}: further reading lists < 2 items"


def _png_widths(path: Path) -> list[int]:
    import base64
    import struct

    widths = []
    for cell in _load(path)["cells"]:
        for out in cell.get("outputs", []):
            png = out.get("data", {}).get("image/png")
            if png:
                header = base64.b64decode("".join(png)[:64])
                widths.append(struct.unpack(">I", header[16:20])[0])  # the PNG's IHDR width
    return widths


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_a_chapter_that_plots_commits_its_figures(path):
    # executed with MPLBACKEND=Agg (as the tests run), a notebook saves no figure at all
    code = "".join(_source(c) for c in _load(path)["cells"] if c["cell_type"] == "code")
    if re.search(r"^\s*(import matplotlib|from matplotlib)", code, re.MULTILINE):
        assert _png_widths(path), (
            f"{path.name}: draws figures but none is committed; re-execute it with matplotlib's "
            "inline backend (unset MPLBACKEND)"
        )


#: chapters whose figures are drawn for the book's text width (688 px: a figure at most 6.8 in
#: wide at matplotlib's 100 dpi is shown at full size, not shrunk)
BOOK_WIDTH_CHAPTERS = ("01", "03", "04", "05", "06", "07", "08", "09", "10", "11", "12",
                       "13")


@pytest.mark.parametrize("path", [p for p in NOTEBOOKS if p.name[:2] in BOOK_WIDTH_CHAPTERS],
                         ids=lambda p: p.name)
def test_figures_fit_the_book_width(path):
    widths = _png_widths(path)
    assert widths, f"{path.name}: no figures committed (executed with a non-inline backend?)"
    assert max(widths) <= 700, f"{path.name}: figures {widths} px wide; the book shows 688 px"


#: the widest code line (columns) that the book's code boxes show without clipping
CODE_WIDTH = 88


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_code_lines_fit_the_book_code_boxes(path):
    long = [
        f"cell {i}, line {j + 1} ({len(line)} columns): {line.strip()[:60]}"
        for i, cell in enumerate(_load(path)["cells"]) if cell["cell_type"] == "code"
        for j, line in enumerate(_source(cell).splitlines()) if len(line) > CODE_WIDTH
    ]
    assert not long, (
        f"{path.name}: code lines over {CODE_WIDTH} columns are clipped in the book; wrap "
        "them:\n" + "\n".join(long))


def _repository_url() -> str:
    import tomllib

    pyproject = NOTEBOOKS_DIR.parent / "pyproject.toml"
    return tomllib.loads(pyproject.read_text(encoding="utf-8"))["project"]["urls"]["Repository"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_a_colab_install_cell_comes_first(path):
    """The first code cell installs crm on a fresh Colab runtime (from the repository that
    pyproject.toml declares) and does nothing elsewhere; its committed output is a local run's."""
    code = [c for c in _load(path)["cells"] if c["cell_type"] == "code"]
    first = _source(code[0])
    assert '"google.colab" in sys.modules' in first, (
        f"{path.name}: the first code cell must be the Colab install cell (guarded by "
        "'\"google.colab\" in sys.modules')")
    assert f'REPO = "{_repository_url()}"' in first, (
        f"{path.name}: the install cell must clone pyproject.toml's [project.urls] Repository")
    assert re.search(r'"/content/crm\[[a-z,]+\]"', first), (
        f"{path.name}: the install cell must pip install the package with the chapter's extras")
    text = "".join(_source({"source": o.get("text", "")}) for o in code[0].get("outputs", []))
    assert "not on Colab" in text, f"{path.name}: the install cell's output is not a local run's"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_a_summary_and_check_yourself_questions_end_the_chapter(path):
    """Before Further reading: a Summary (3-6 bullets) and 3-5 questions whose answers are in
    MyST dropdowns (collapsed on the site)."""
    cells = [_source(c) for c in _load(path)["cells"] if c["cell_type"] == "markdown"]
    summary = [s for s in cells if re.search(r"^##\s+Summary\b", s, re.MULTILINE)]
    assert summary, f"{path.name}: no '## Summary' cell"
    text = summary[0]
    part = text.split("## Check yourself")[0]
    bullets = re.findall(r"^\* ", part, re.MULTILINE)
    assert 3 <= len(bullets) <= 6, f"{path.name}: the summary has {len(bullets)} bullets"
    assert "## Check yourself" in text, f"{path.name}: no '## Check yourself' after the summary"
    questions = re.findall(r"^:::\{dropdown\}", text, re.MULTILINE)
    assert 3 <= len(questions) <= 5, f"{path.name}: {len(questions)} check-yourself dropdowns"
    reading = next(i for i, s in enumerate(cells) if re.match(r"##\s+Further reading", s))
    assert cells.index(text) < reading, f"{path.name}: the summary must come before Further reading"
