#!/usr/bin/env python
"""Build the crm book (Jupyter Book 1.x) in one command; exit non-zero on any warning.

    python scripts/build_book.py                 # sources staged in book/, site in book/_build/html
    python scripts/build_book.py --stage DIR     # stage and build elsewhere (book/ is only read)

Steps:

1. remove the previous build (``<stage>/_build``);
2. generate the pages that come from the code: one API page per public module of ``crm`` and
   ``gridworlds`` (Sphinx autodoc + napoleon, Google style), one page per example world from
   its module docstring (with a picture and the table of its registered ids), the chapters
   (a copy of ``notebooks/``, committed outputs and all: nothing is executed; each gets a
   "run this chapter yourself" note under its title) and ``_toc.yml``, which lists the
   hand-written pages (``intro.md``, the learner's aids ``AIDS``, the primers ``PRIMERS``
   before their chapter, ``migration.md``) and every ``notebooks/NN_*.ipynb`` found, in order;
3. ``jupyter-book build <stage> -W --keep-going``;
4. check the result: every page of the table of contents was written, and no page loads
   anything from the internet (scripts, style sheets, fonts, images).

Chapters missing from the expected 01..10, and notebooks without committed outputs, are
reported; the latter is an error (the book shows committed outputs), unless
``--allow-unexecuted``. A manifest of the built pages is written to
``<stage>/_build/crm-book.json`` for ``scripts/check_book.py``.
"""

from __future__ import annotations

import argparse
import ast
import enum
import importlib
import inspect
import json
import os
import pkgutil
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"
NOTEBOOKS = ROOT / "notebooks"
PACKAGES = ("crm", "gridworlds")
#: the chapters the book is planned to have: notebooks/01_*.ipynb .. notebooks/13_*.ipynb
EXPECTED_CHAPTERS = range(1, 14)
#: hand-written pages: the learner's aids, listed before the chapters in the table of contents
AIDS = ("run", "glossary", "troubleshooting")
#: hand-written pages placed in the chapters, before the chapter of that number
PRIMERS = {7: "deep_rl_primer"}
#: hand-written sources copied from book/ when staging elsewhere
SOURCES = ("_config.yml", "intro.md", "migration.md", "_ext", "_static",
           *(f"{p}.md" for p in (*AIDS, *PRIMERS.values())))
#: what every staged chapter shows under its title (the committed notebook is not changed)
CHAPTER_BANNER = (":::{admonition} Run this chapter yourself\n:class: tip\n"
                  "Download it (button at the top) or clone the repository, then follow "
                  "{doc}`/run`. New words are in the {doc}`/glossary`; what an error means and "
                  "what to do is in {doc}`/troubleshooting`.\n:::")
#: generated inside the stage (ignored by git when the stage is book/)
GENERATED = ("api", "worlds", "notebooks", "_toc.yml", "_config.generated.yml")
CHAPTER_RE = re.compile(r"^(\d\d)_[A-Za-z0-9_\-]+\.ipynb$")
WARNING_RE = re.compile(r"(WARNING|ERROR|CRITICAL|SEVERE):")
# resources a browser fetches by itself (links the reader clicks are fine)
EXTERNAL_RE = [
    re.compile(r"<script\b[^>]*\bsrc=[\"']((?:https?:)?//[^\"']+)", re.I),
    re.compile(r"<link\b(?=[^>]*\brel=[\"'](?:stylesheet|preload|icon|shortcut icon|modulepreload"
               r"|prefetch)[\"'])[^>]*\bhref=[\"']((?:https?:)?//[^\"']+)", re.I),
    re.compile(r"<(?:img|iframe|source|video|audio|embed)\b[^>]*\bsrc=[\"']((?:https?:)?//[^\"']+)",
               re.I),
    re.compile(r"@import\s+(?:url\()?[\"']?((?:https?:)?//[^\"')]+)", re.I),
]
CSS_URL_RE = re.compile(r"url\(\s*[\"']?((?:https?:)?//[^\"')]+)", re.I)

#: the key of pyproject's ``[project.urls]`` that names the repository: the one place the book
#: (repository button, launch buttons, ``run.md``'s clone command) takes its URL from
REPOSITORY_KEY = "Repository"
#: what a hand-written page writes where the repository's URL goes (``_ext/crm_book.py``
#: replaces it with the configured URL as Sphinx reads the page)
REPOSITORY_PLACEHOLDER = "REPOSITORY-URL"
#: the configuration jupyter-book reads: ``_config.yml`` with the repository filled in
#: (generated in the stage, ignored by git)
GENERATED_CONFIG = "_config.generated.yml"


def repository_url() -> str:
    """The repository's URL, from ``[project.urls]`` of ``pyproject.toml``."""
    import tomllib

    urls = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    url = urls.get("project", {}).get("urls", {}).get(REPOSITORY_KEY, "")
    if not url:
        raise SystemExit(f"pyproject.toml has no [project.urls] {REPOSITORY_KEY} = \"...\": the "
                         "book's repository and launch buttons need it")
    return url.rstrip("/")


def write_config(stage: Path) -> Path:
    """``_config.yml`` with the repository's URL (:func:`repository_url`) filled in, written
    to :data:`GENERATED_CONFIG`: the repository button, and the Binder and Colab launch
    buttons of the chapters (links only: nothing is loaded from them)."""
    import yaml

    config = yaml.safe_load((stage / "_config.yml").read_text(encoding="utf-8"))
    url = repository_url()
    config.setdefault("repository", {})["url"] = url
    # sphinx.config's html_theme_options replaces (not merges) what jupyter-book derives from
    # the html, repository and launch_buttons sections: copy those in
    theme = config["sphinx"]["config"].setdefault("html_theme_options", {})
    html, repository = config.get("html", {}), config["repository"]
    theme.update({
        "repository_url": url,
        "repository_branch": repository.get("branch", "main"),
        "path_to_docs": repository.get("path_to_book", ""),
        "use_repository_button": bool(html.get("use_repository_button")),
        "use_issues_button": bool(html.get("use_issues_button")),
        "use_edit_page_button": bool(html.get("use_edit_page_button")),
        "launch_buttons": config.get("launch_buttons", {}),
    })
    path = stage / GENERATED_CONFIG
    path.write_text("# Generated by scripts/build_book.py from _config.yml and pyproject.toml's "
                    "[project.urls]: do not edit.\n"
                    + yaml.safe_dump(config, sort_keys=False, allow_unicode=True),
                    encoding="utf-8")
    return path


#: generated world page -> (its first line of docstring text, source file, that line's number)
WORLD_SOURCES: dict[str, tuple[int, Path, int]] = {}
WORLD_WARNING_RE = re.compile(r"(worlds/\w+\.rst):(\d+):")


def locate(line: str) -> str:
    """Add the docstring's source line to a warning about a generated world page."""
    match = WORLD_WARNING_RE.search(line)
    if match and match.group(1) in WORLD_SOURCES:
        first, source, source_line = WORLD_SOURCES[match.group(1)]
        n = int(match.group(2))
        if n >= first:
            rel = source.relative_to(ROOT) if source.is_relative_to(ROOT) else source
            return f"{line}  [module docstring: {rel}:{source_line + n - first}]"
    return line


class Problems:
    """Warnings collected outside Sphinx; any of them makes the build fail."""

    def __init__(self) -> None:
        self.items: list[str] = []

    def warn(self, message: str) -> None:
        self.items.append(message)
        print(f"WARNING: {message}", flush=True)


# ---------------------------------------------------------------------------------- chapters


def notebook_title(path: Path) -> str | None:
    """The first Markdown heading of a notebook (its chapter title), or None."""
    nb = json.loads(path.read_text(encoding="utf-8"))
    for cell in nb.get("cells", []):
        if cell.get("cell_type") != "markdown":
            continue
        for line in "".join(cell.get("source", [])).splitlines():
            if line.startswith("#"):
                return line.lstrip("#").strip()
    return None


def unexecuted_code_cells(path: Path) -> tuple[int, int]:
    """(code cells, code cells never executed) of a notebook."""
    nb = json.loads(path.read_text(encoding="utf-8"))
    code = [c for c in nb.get("cells", []) if c.get("cell_type") == "code"
            and "".join(c.get("source", [])).strip()]
    never = [c for c in code if c.get("execution_count") is None and not c.get("outputs")]
    return len(code), len(never)


def find_chapters(notebooks: Path, problems: Problems) -> list[Path]:
    found = []
    for path in sorted(notebooks.glob("*.ipynb")) if notebooks.is_dir() else []:
        if CHAPTER_RE.match(path.name):
            found.append(path)
        else:
            problems.warn(f"{path.relative_to(ROOT)} is not named NN_title.ipynb: not in the book")
    numbers = [int(p.name[:2]) for p in found]
    for n in sorted({n for n in numbers if numbers.count(n) > 1}):
        problems.warn(f"two notebooks are numbered {n:02d}: "
                      + ", ".join(p.name for p in found if int(p.name[:2]) == n))
    missing = [n for n in EXPECTED_CHAPTERS if n not in numbers]
    print(f"chapters found: {', '.join(p.name for p in found) or 'none'}")
    if missing:
        print("chapters MISSING from the expected "
              f"{EXPECTED_CHAPTERS[0]:02d}..{EXPECTED_CHAPTERS[-1]:02d}: "
              + ", ".join(f"{n:02d}_*.ipynb" for n in missing)
              + " (the book is built without them)")
    return found


WIDGET_MIME = "application/vnd.jupyter.widget-view+json"
WIDGET_NOTE = ("<div class=\"crm-widget-note\"><strong>Interactive control</strong> "
               "(ipywidgets): it needs a running kernel, so the site cannot show it. Download "
               "the notebook (button at the top of the page) and run it to use the control; "
               "the cells below drive it from code.</div>")


# matplotlib's ``Animation.to_jshtml`` links Font Awesome 4 from a CDN for its buttons; the
# theme already ships Font Awesome (its script draws ``<i class="fa ...">`` icons), so the staged
# copy drops the link and the page stays offline.
CDN_STYLESHEET_RE = re.compile(
    r'<link\s+rel="stylesheet"\s+href="https://[^"]*font-awesome[^"]*"\s*/?>\n?', re.I)


def _html_lines(text) -> str:
    return "".join(text) if isinstance(text, list) else text


def _is_progress_bar(output: dict, states: dict) -> bool:
    """Whether an output is a tqdm.auto bar: a box of widgets one of which is a progress bar."""
    view = (output.get("data") or {}).get(WIDGET_MIME)
    if not view:
        return False
    model = states.get(view.get("model_id"), {})
    children = [str(c).removeprefix("IPY_MODEL_")
                for c in model.get("state", {}).get("children", [])]
    return any(states.get(c, {}).get("model_name", "").endswith("ProgressModel") for c in children)


def add_banner(path: Path) -> None:
    """Insert :data:`CHAPTER_BANNER` after a staged chapter's first (title) cell."""
    nb = json.loads(path.read_text(encoding="utf-8"))
    cell = {"cell_type": "markdown", "id": "crm-run-yourself", "metadata": {},
            "source": CHAPTER_BANNER}
    nb["cells"].insert(1, cell)
    path.write_text(json.dumps(nb, indent=1, ensure_ascii=False), encoding="utf-8")


def make_static(path: Path) -> int:
    """Make a staged notebook's outputs renderable offline; returns how many were changed.

    A widget view is only a reference to a model that lives in a kernel: on a static site it
    would render as nothing (or as its Python repr), so it becomes a note; a tqdm progress bar,
    whose saved state is its first frame, is dropped. An HTML output that
    links a CDN stylesheet the theme already provides loses the link. The committed notebook is
    not changed.
    """
    nb = json.loads(path.read_text(encoding="utf-8"))
    states = (nb.get("metadata", {}).get("widgets", {})
              .get("application/vnd.jupyter.widget-state+json", {}).get("state", {}))
    count = 0
    for cell in nb.get("cells", []):
        outputs = cell.get("outputs", []) or []
        bars = [o for o in outputs if _is_progress_bar(o, states)]
        if bars:  # a tqdm bar's saved state is its first frame; a static page needs none
            cell["outputs"] = outputs = [o for o in outputs if o not in bars]
            count += len(bars)
        for output in outputs:
            data = output.get("data") or {}
            if WIDGET_MIME in data:
                output["data"] = {"text/html": WIDGET_NOTE,
                                  "text/plain": "[interactive control: run the notebook]"}
                count += 1
            elif "text/html" in data:
                html = _html_lines(data["text/html"])
                local = CDN_STYLESHEET_RE.sub("", html)
                if local != html:
                    data["text/html"] = local
                    count += 1
    dropped = nb.get("metadata", {}).pop("widgets", None) is not None
    if count or dropped:
        path.write_text(json.dumps(nb, indent=1, ensure_ascii=False), encoding="utf-8")
    return count


def stage_notebooks(chapters: list[Path], stage: Path, problems: Problems,
                    allow_unexecuted: bool) -> None:
    dest = stage / "notebooks"
    shutil.copytree(NOTEBOOKS, dest, ignore=shutil.ignore_patterns(
        ".ipynb_checkpoints", "__pycache__", "*.pyc", ".*"))
    for path in chapters:
        make_static(dest / path.name)
        add_banner(dest / path.name)
        if notebook_title(path) is None:
            problems.warn(f"notebooks/{path.name} has no Markdown heading to be its title")
        code, never = unexecuted_code_cells(path)
        if code and never:
            message = (f"notebooks/{path.name}: {never} of {code} code cells have no committed "
                       "output (run the notebook and save it with its outputs)")
            if allow_unexecuted:
                print(f"note: {message}")
            else:
                problems.warn(message)


# ---------------------------------------------------------------------------------- API pages


def public_modules(problems: Problems) -> list[str]:
    names = []
    for package in PACKAGES:
        pkg = importlib.import_module(package)
        names.append(package)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=package + "."):
            if any(part.startswith("_") for part in info.name.split(".")):
                continue
            names.append(info.name)
    modules = []
    for name in names:
        try:
            importlib.import_module(name)
        except Exception as err:  # pragma: no cover - reported, not hidden
            problems.warn(f"cannot import {name}: {type(err).__name__}: {err}")
            continue
        modules.append(name)
    return modules


def exported(mod) -> list[str]:
    names = getattr(mod, "__all__", None)
    if names is not None:
        return list(names)
    return [n for n, v in vars(mod).items() if not n.startswith("_")
            and (inspect.isclass(v) or inspect.isfunction(v))
            and getattr(v, "__module__", None) == mod.__name__]


def assigned_names(mod) -> set[str]:
    """Names a module's own source assigns at top level."""
    try:
        tree = ast.parse(inspect.getsource(mod))
    except (OSError, TypeError):
        return set()
    out = set()
    for node in tree.body:
        targets = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, ast.AnnAssign):
            targets = [node.target]
        for t in targets:
            if isinstance(t, ast.Name):
                out.add(t.id)
    return out


def home_of(obj, modules: list[str]) -> str | None:
    """The module page that documents a class or function.

    The highest package between the top level and the defining module that exports it
    (``crm.automaton`` for ``RewardMachine``), else the defining module itself, else (private
    module) the nearest public package that exports it.
    """
    defining = getattr(obj, "__module__", None) or ""
    parts = defining.split(".")
    if parts[0] not in PACKAGES:
        return None
    name = obj.__name__
    for i in range(2, len(parts) + 1):
        candidate = ".".join(parts[:i])
        if candidate not in modules:
            continue
        if candidate == defining or name in getattr(sys.modules[candidate], "__all__", ()):
            return candidate
    for i in range(len(parts) - 1, 0, -1):
        candidate = ".".join(parts[:i])
        if candidate in modules and name in getattr(sys.modules[candidate], "__all__", ()):
            return candidate
    return None


def role_of(obj) -> str:
    if inspect.isclass(obj):
        return "exc" if issubclass(obj, BaseException) else "class"
    if inspect.ismodule(obj):
        return "mod"
    if inspect.isroutine(obj):
        return "func"
    return "data"  # constants, and instances (even callable ones, such as an experiment)


def title(text: str, char: str = "=") -> str:
    return f"{text}\n{char * len(text)}\n"


def world_modules(modules: list[str]) -> list[str]:
    return [m for m in modules if m.startswith("gridworlds.")
            and hasattr(sys.modules[m], "ENV_IDS") and hasattr(sys.modules[m], "register")]


def api_page(name: str, modules: list[str], worlds: list[str]) -> str:
    mod = sys.modules[name]
    lines = [title(name), ""]
    if name in worlds:
        summary = inspect.cleandoc(mod.__doc__ or "").split("\n\n")[0]
        lines += [f".. py:module:: {name}", "", summary, "",
                  f"The world, its events, tasks and registered ids are described on "
                  f":doc:`/worlds/{name.split('.')[-1]}`.", ""]
    else:
        lines += [f".. automodule:: {name}", ""]
    own = assigned_names(mod)
    documented, elsewhere, submodules = [], [], []
    for attr in exported(mod):
        obj = getattr(mod, attr, None)
        if obj is None:
            continue
        kind = role_of(obj)
        if kind == "mod":
            submodules.append(obj.__name__)
        elif kind == "data":
            if attr in own:
                documented.append((attr, obj, kind))
        else:
            home = home_of(obj, modules)
            if home == name:
                documented.append((attr, obj, kind))
            elif home is not None:
                elsewhere.append((attr, f"{home}.{obj.__name__}", kind))
    for attr, obj, kind in documented:
        if kind == "class":
            lines += [f".. autoclass:: {name}.{attr}", "   :members:", "   :show-inheritance:"]
            if issubclass(obj, enum.Enum):
                lines.append("   :undoc-members:")
            # no private members: the hooks a subclass overrides (``CrossProduct._get_obs``)
            # are named in the class docstring; listing them made the page read as if
            # underscore methods were API to call
        elif kind == "exc":
            lines += [f".. autoexception:: {name}.{attr}", "   :members:",
                      "   :show-inheritance:"]
        elif kind == "func":
            lines += [f".. autofunction:: {name}.{attr}"]
        else:
            simple = isinstance(obj, (int, float, str, bool)) or (
                isinstance(obj, tuple) and len(repr(obj)) < 400)
            lines += [f".. autodata:: {name}.{attr}"]
            if not simple:
                lines.append("   :no-value:")
        lines.append("")
    if submodules:
        lines += [title("Modules", "-"), ""]
        lines += [f"* :mod:`{m}`" for m in submodules] + [""]
    if elsewhere:
        lines += [title("Also importable from here", "-"), ""]
        lines += [f"* :{kind}:`~{target}` (``{name}.{attr}``)" for attr, target, kind in elsewhere]
        lines.append("")
    return "\n".join(lines)


def write_api(stage: Path, modules: list[str], worlds: list[str]) -> list[str]:
    api = stage / "api"
    api.mkdir()
    pages = []
    for name in modules:
        (api / f"{name}.rst").write_text(api_page(name, modules, worlds), encoding="utf-8")
        pages.append(f"api/{name}")
    groups = {p: [m for m in modules if m.split(".")[0] == p] for p in PACKAGES}
    index = ["# API reference", "",
             "Generated from the docstrings of the code (Google style). Each object is "
             "documented once, in the module users import it from; the other modules that "
             "re-export it link to it.", ""]
    for package, names in groups.items():
        index += [f"## `{package}`", ""]
        for m in names:
            doc = inspect.cleandoc(sys.modules[m].__doc__ or "").split("\n")[0]
            doc = re.sub(r":\w+:`~?([^`]+)`", r"`\1`", doc).replace("``", "`")
            index.append(f"* {{doc}}`{m} <{m}>` — {doc}" if doc else f"* {{doc}}`{m} <{m}>`")
        index.append("")
    (api / "index.md").write_text("\n".join(index), encoding="utf-8")
    return pages


# ---------------------------------------------------------------------------------- worlds


def _save_rgb(array, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image

    matplotlib.image.imsave(path, array)


def describe_space(space) -> str:
    """A one-line description of a Gymnasium space (bounds only when they are short)."""
    import numpy as np
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        text = f"Box(shape={space.shape}, dtype={space.dtype}"
        if space.low.size <= 4:
            low, high = space.low.reshape(-1).tolist(), space.high.reshape(-1).tolist()
            text += f", low={np.round(low, 3).tolist()}, high={np.round(high, 3).tolist()}"
        return text + ")"
    return " ".join(str(space).split())


def render_picture(mod, stage: Path, problems: Problems) -> tuple[str, str] | None:
    """Render the world's first registered id after ``reset(seed=0)`` into a PNG."""
    import gymnasium as gym
    import numpy as np

    short = mod.__name__.split(".")[-1]
    for env_id in mod.ENV_IDS:
        try:
            env = gym.make(env_id, render_mode="rgb_array")
        except Exception:
            continue
        try:
            env.reset(seed=0)
            frame = env.render()
            if isinstance(frame, np.ndarray) and frame.ndim == 3:
                _save_rgb(frame, stage / "worlds" / f"{short}.png")
                return f"{short}.png", env_id
        except Exception as err:
            problems.warn(f"cannot render {env_id}: {type(err).__name__}: {err}")
        finally:
            env.close()
        return None
    return None


def world_page(name: str, stage: Path, problems: Problems) -> str:
    import gymnasium as gym

    mod = sys.modules[name]
    short = name.split(".")[-1]
    doc = inspect.cleandoc(mod.__doc__ or "")
    first, _, rest = doc.partition("\n")
    heading, _, lead = first.partition(":")
    if not lead:
        heading, lead = short.capitalize(), first
    lead = lead.strip()
    lead = lead[:1].upper() + lead[1:]
    lines = [f".. currentmodule:: {name}", "", title(heading.strip()), "", lead, ""]
    picture = render_picture(mod, stage, problems)
    if picture:
        file, env_id = picture
        lines += [f".. image:: {file}", f"   :alt: {heading.strip()} after reset(seed=0)",
                  "   :width: 480px", "   :align: center", "",
                  ".. rst-class:: crm-caption", "",
                  f"``gymnasium.make(\"{env_id}\", render_mode=\"rgb_array\")`` after "
                  "``reset(seed=0)``, as ``render()`` draws it.", ""]
    lines += [f"*This page is generated from the docstring of* :mod:`{name}` *(API:* "
              f":doc:`/api/{name}`\\ *).*", ""]
    # remember where the docstring's text lands, to point warnings at the source line
    body = rest.lstrip("\n")
    skipped = len(rest) - len(body)
    first_rst_line = sum(item.count("\n") + 1 for item in lines) + 1
    source = Path(inspect.getsourcefile(mod))
    tree = ast.parse(source.read_text(encoding="utf-8"))
    doc_line = tree.body[0].lineno if tree.body and isinstance(tree.body[0], ast.Expr) else 1
    WORLD_SOURCES[f"worlds/{short}.rst"] = (first_rst_line, source, doc_line + 1 + skipped)
    lines += [body.rstrip("\n"), ""]

    ids = list(mod.ENV_IDS)
    rows = []
    for env_id in ids:
        try:
            env = gym.make(env_id)
            rows.append((env_id, describe_space(env.observation_space),
                         describe_space(env.action_space)))
            env.close()
        except Exception as err:
            problems.warn(f"cannot make {env_id}: {type(err).__name__}: {err}")
    if rows:
        lines += [title("Registered ids, as built", "-"), "",
                  "Made with ``gymnasium.make(id)`` (``import gridworlds`` registers them) when "
                  "this page was built.", "",
                  ".. list-table::", "   :header-rows: 1", "   :widths: 30 45 25", "",
                  "   * - id", "     - observation space", "     - action space"]
        for env_id, obs, act in rows:
            lines += [f"   * - ``{env_id}``", f"     - ``{obs}``", f"     - ``{act}``"]
        lines.append("")
    return "\n".join(lines)


#: the landing figure's width (inches at 100 dpi: 480 px, shown at full size on a laptop)
OVERVIEW_WIDTH = 4.8
#: its smallest font (points): 10.5 pt in 4.8 inches is 11.7 px when shown 390 px wide
OVERVIEW_FONTSIZE = 10.5


def overview_figure():
    """The landing page's picture: OfficeWorld with a route above the coffee task's machine.

    Drawn narrow (:data:`OVERVIEW_WIDTH`) with the machine at its natural size (no scaling to
    an axes: its labels keep :data:`OVERVIEW_FONTSIZE`; what does not fit goes to the edge
    key), so that on a phone, where the picture is shrunk to the screen, the text stays
    readable. Returns the matplotlib figure.
    """
    import matplotlib

    matplotlib.use("Agg")

    from crm.viz import draw
    from gridworlds.office import CELL_PIXELS, HEIGHT, CoffeeTask, OfficeAction, OfficeWorld

    world = OfficeWorld(render_mode="rgb_array")
    s, _ = world.reset(seed=0)
    cells = [tuple(s)]
    for ch in "LUURUULURURDRDD":  # notebook 01's route: corner A, coffee, office
        s, *_ = world.step(getattr(OfficeAction, {"U": "UP", "R": "RIGHT", "D": "DOWN",
                                                  "L": "LEFT"}[ch]))
        cells.append(tuple(s))
    picture = world.render()
    width = OVERVIEW_WIDTH
    machine = draw(CoffeeTask(), fontsize=OVERVIEW_FONTSIZE, max_width=width,
                   title="the machine (the coffee task) reads the route's labels")
    fig = machine.figure
    m_w, m_h = fig.get_size_inches()
    title_h = 0.55  # two lines of the world's title
    p_h, p_w = picture.shape[0] / 100, picture.shape[1] / 100  # the map at its own pixels
    height = m_h + p_h + title_h + 0.1
    fig.set_size_inches(width, height)
    # the machine keeps its size in inches (its data units): no font is scaled
    machine.set_position(((width - m_w) / 2 / width, 0, m_w / width, m_h / height))
    ax = fig.add_axes(((width - p_w) / 2 / width, (m_h + 0.1) / height, p_w / width,
                       p_h / height))
    ax.imshow(picture)
    ax.plot([x * CELL_PIXELS + CELL_PIXELS / 2 for x, _ in cells],
            [(HEIGHT - 1 - y) * CELL_PIXELS + CELL_PIXELS / 2 for _, y in cells],
            "-o", color="black", ms=3, lw=1.5)
    ax.set_title("the ground env (OfficeWorld) and a route:\ncoffee (F), then the office (G)",
                 fontsize=OVERVIEW_FONTSIZE + 0.5)
    ax.axis("off")
    return fig


def write_overview(stage: Path) -> None:
    """Save :func:`overview_figure` as ``worlds/crm-overview.png`` (100 dpi)."""
    import matplotlib.pyplot as plt

    fig = overview_figure()
    fig.savefig(stage / "worlds" / "crm-overview.png", dpi=100)
    plt.close(fig)


def write_worlds(stage: Path, worlds: list[str], problems: Problems) -> list[str]:
    out = stage / "worlds"
    out.mkdir()
    pages = []
    for name in worlds:
        short = name.split(".")[-1]
        (out / f"{short}.rst").write_text(world_page(name, stage, problems), encoding="utf-8")
        pages.append(f"worlds/{short}")
    index = ["# Example worlds", "",
             "The `gridworlds` package ships the worlds the chapters use. `import gridworlds` "
             "registers each world, and each of its tasks as a ready cross-product, with "
             "Gymnasium under the `gridworlds/` namespace. Each page below is generated from "
             "the world's module docstring.", ""]
    for name, page in zip(worlds, pages):
        summary = inspect.cleandoc(sys.modules[name].__doc__ or "").split("\n")[0]
        index.append(f"* {{doc}}`{page.split('/')[-1]}` — {summary}")
    index.append("")
    (out / "index.md").write_text("\n".join(index), encoding="utf-8")
    return pages


# ---------------------------------------------------------------------------------- toc


def write_toc(stage: Path, chapters: list[Path], worlds: list[str], api: list[str]) -> None:
    lines = ["# Generated by scripts/build_book.py: do not edit (notebooks/NN_*.ipynb, in order).",
             "format: jb-book", "root: intro", "parts:"]
    lines += ["  - caption: Start here", "    chapters:"]
    lines += [f"      - file: {page}" for page in AIDS]
    lines += ["  - caption: Chapters", "    chapters:"]
    numbers = {int(p.name[:2]) for p in chapters}
    for p in chapters:
        if int(p.name[:2]) in PRIMERS:
            lines.append(f"      - file: {PRIMERS[int(p.name[:2])]}")
        lines.append(f"      - file: notebooks/{p.stem}")
    # a primer whose chapter is missing still needs a place (else Sphinx warns: orphan page)
    lines += [f"      - file: {page}" for n, page in PRIMERS.items() if n not in numbers]
    lines += ["  - caption: Reference", "    chapters:", "      - file: worlds/index"]
    if worlds:
        lines += ["        sections:"] + [f"          - file: {w}" for w in worlds]
    lines += ["      - file: api/index", "        sections:"]
    lines += [f"          - file: {a}" for a in api]
    lines += ["      - file: migration", ""]
    (stage / "_toc.yml").write_text("\n".join(lines), encoding="utf-8")


# ---------------------------------------------------------------------------------- build


def jupyter_book() -> list[str]:
    exe = Path(sys.executable).with_name("jupyter-book")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("jupyter-book")
    if found:
        return [found]
    return [sys.executable, "-m", "jupyter_book.cli.main"]


def run_build(stage: Path, problems: Problems) -> int:
    env = dict(os.environ, CRM_BOOK_ROOT=str(ROOT), MPLBACKEND="Agg", OMP_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
               PYDEVD_DISABLE_FILE_VALIDATION="1")
    cmd = jupyter_book() + ["build", str(stage), "-W", "--keep-going", "--builder", "html",
                            "--config", str(write_config(stage))]
    print("$", " ".join(cmd), flush=True)
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, bufsize=1)
    sphinx_warnings = []
    assert proc.stdout is not None
    for line in proc.stdout:
        sys.stdout.write(line)
        if WARNING_RE.search(line):
            sphinx_warnings.append(locate(re.sub(r"\x1b\[[0-9;]*m", "", line.rstrip())))
    rc = proc.wait()
    for line in sphinx_warnings:
        problems.items.append(line)
    return rc


def check_output(stage: Path, pages: list[str], problems: Problems) -> None:
    html = stage / "_build" / "html"
    for page in pages:
        if not (html / f"{page}.html").is_file():
            problems.warn(f"page {page} of the table of contents was not built")
    for path in sorted(html.rglob("*.html")):
        text = path.read_text(encoding="utf-8", errors="replace")
        for pattern in EXTERNAL_RE:
            for url in pattern.findall(text):
                problems.warn(f"{path.relative_to(html)} loads {url} from the internet")
    for path in sorted(html.rglob("*.css")):
        text = path.read_text(encoding="utf-8", errors="replace")
        for url in CSS_URL_RE.findall(text):
            problems.warn(f"{path.relative_to(html)} loads {url} from the internet")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stage", type=Path, default=BOOK,
                        help="where to put the book's sources and _build (default: book/)")
    parser.add_argument("--allow-unexecuted", action="store_true",
                        help="only note notebooks without committed outputs")
    parser.add_argument("--no-build", action="store_true",
                        help="generate the sources only")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    problems = Problems()
    stage = args.stage.resolve()

    shutil.rmtree(stage / "_build", ignore_errors=True)
    if stage != BOOK.resolve():
        if stage.exists() and any(stage.iterdir()) and not (stage / "_config.yml").exists():
            print(f"refusing to replace {stage}: it is not empty and holds no earlier stage")
            return 2
        shutil.rmtree(stage, ignore_errors=True)
        stage.mkdir(parents=True)
        for name in SOURCES:
            src = BOOK / name
            if src.is_dir():
                shutil.copytree(src, stage / name, ignore=shutil.ignore_patterns("__pycache__"))
            elif src.exists():
                shutil.copy2(src, stage / name)
    for name in GENERATED:
        target = stage / name
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()

    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.path.insert(0, str(ROOT))
    chapters = find_chapters(NOTEBOOKS, problems)
    stage_notebooks(chapters, stage, problems, args.allow_unexecuted)
    modules = public_modules(problems)
    worlds = world_modules(modules)
    world_pages = write_worlds(stage, worlds, problems)
    write_overview(stage)
    api_pages = write_api(stage, modules, worlds)
    write_toc(stage, chapters, world_pages, api_pages)
    generated = time.perf_counter() - start
    print(f"generated {len(api_pages)} API pages, {len(world_pages)} world pages, "
          f"{len(chapters)} chapters in {generated:.1f}s")
    if args.no_build:
        return 1 if problems.items else 0

    rc = run_build(stage, problems)
    pages = (["intro", *AIDS, *PRIMERS.values()] + [f"notebooks/{p.stem}" for p in chapters]
             + ["worlds/index"]
             + world_pages + ["api/index"] + api_pages + ["migration"])
    if (stage / "_build" / "html").is_dir():
        check_output(stage, pages, problems)
        extras = [p for p in ("genindex", "py-modindex", "search")
                  if (stage / "_build" / "html" / f"{p}.html").is_file()]
        manifest = {
            "pages": pages + extras,
            "chapters": [f"notebooks/{p.stem}" for p in chapters],
            "missing_chapters": [f"{n:02d}" for n in EXPECTED_CHAPTERS
                                 if n not in {int(p.name[:2]) for p in chapters}],
        }
        (stage / "_build" / "crm-book.json").write_text(json.dumps(manifest, indent=1))
    elapsed = time.perf_counter() - start
    print()
    if problems.items or rc:
        print(f"BOOK BUILD FAILED in {elapsed:.1f}s: jupyter-book exit status {rc}, "
              f"{len(problems.items)} warning(s):")
        for item in problems.items:
            print("  " + item)
        return 1
    index = stage / "_build" / "html" / "index.html"
    print(f"book built without warnings in {elapsed:.1f}s: {index}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
