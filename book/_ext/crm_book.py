"""Sphinx glue of the crm book (loaded through ``sphinx.local_extensions`` in ``_config.yml``).

* Puts the repository root on ``sys.path``, so the API pages document the checkout's ``crm`` and
  ``gridworlds`` even where they are not installed.
* Resolves a cross-reference to an object of ``crm`` or ``gridworlds`` by the name it was
  written with, wherever the API reference documents it (``:class:`CrossProduct``` in
  ``crm.agents.tabular`` links to ``crm.crossproduct.CrossProduct``). A reference to a public
  object that the API reference does not document at all is a warning: with ``-W`` it fails
  the build, instead of silently rendering as plain text.
* A method of ours without a docstring of its own would show the docstring it inherits from
  Gymnasium or Stable-Baselines3 (in their own markup); it gets a one-line pointer instead.
* Makes every picture a link to its full-size image (wide figures are shown at the text
  width).
* Switches off ``sphinx_thebe`` (which Jupyter Book always loads): the site has no live code
  cells, and with Sphinx 7.4 it writes its inline ``const THEBE_JS_URL`` script twice into every
  page, a console error ("Identifier 'THEBE_JS_URL' has already been declared").
"""

from __future__ import annotations

import importlib
import inspect
import os
import re
import sys
from pathlib import Path

from sphinx.util import logging

logger = logging.getLogger(__name__)

ROOT = Path(os.environ.get("CRM_BOOK_ROOT", Path(__file__).resolve().parents[2]))
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

OURS = ("crm", "gridworlds")
_MISSING = object()


def _ours(name: str) -> bool:
    return name.split(".")[0] in OURS


def _private(name: str) -> bool:
    return any(part.startswith("_") and not part.startswith("__") for part in name.split("."))


def _lookup(dotted: str):
    """The object a dotted name denotes, or ``_MISSING``."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except Exception:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return _MISSING
        return obj
    return _MISSING


def _owner(obj) -> str:
    """The module that defines ``obj`` ('' when it is not a class, function or module)."""
    if inspect.ismodule(obj):
        return obj.__name__
    obj = inspect.unwrap(obj) if callable(obj) else obj
    if isinstance(obj, (property, staticmethod, classmethod)):
        obj = getattr(obj, "fget", None) or getattr(obj, "__func__", None)
    return getattr(obj, "__module__", "") or ""


def _candidates(node) -> list[str]:
    target = node.get("reftarget", "").lstrip("~.")
    if not target:
        return []
    module = node.get("py:module") or ""
    cls = node.get("py:class") or ""
    names = []
    if module and _ours(module):
        if cls:
            names.append(f"{module}.{cls}.{target}")
        names.append(f"{module}.{target}")
    if _ours(target):
        names.append(target)
    return names


def resolve_ours(app, env, node, contnode):
    """``missing-reference`` handler (see the module docstring)."""
    if node.get("refdomain") != "py":
        return None
    domain = env.get_domain("py")
    for name in _candidates(node):
        obj = _lookup(name)
        if obj is _MISSING or not _ours(_owner(obj)):
            continue
        if isinstance(obj, (int, float, str, bytes, tuple, frozenset, dict, list)):
            return None  # a constant: documented or not, nothing to link
        short = name.rsplit(".", 1)[-1]
        for documented in list(domain.objects):
            if documented.rsplit(".", 1)[-1] == short and _lookup(documented) is obj:
                new = node.deepcopy()
                new["reftarget"] = documented
                return domain.resolve_xref(env, node["refdoc"], app.builder,
                                           node.get("reftype") or "obj", documented, new,
                                           contnode)
        if _private(name) or _private(_owner(obj)) or node.get("reftype") in ("obj", "data"):
            return None  # implementation details and annotations may stay plain text
        logger.warning(
            "cross-reference %r denotes %s, which the API reference does not document",
            node.get("reftarget"), name, location=node, type="crm", subtype="missing-api",
        )
        return None
    return None


def _inherited_from_outside(name: str):
    """For ``pkg.mod.Class.meth`` of ours without its own docstring, the foreign class whose
    docstring autodoc would show; else None."""
    module_cls, _, attr = name.rpartition(".")
    cls = _lookup(module_cls)
    if cls is _MISSING or not inspect.isclass(cls) or not _ours(cls.__module__):
        return None
    for klass in cls.__mro__:
        if attr in vars(klass):
            raw = vars(klass)[attr]
            func = getattr(raw, "__func__", None) or getattr(raw, "fget", None) or raw
            if getattr(func, "__doc__", None):
                return None if _ours(klass.__module__) else klass
            if not _ours(klass.__module__):
                return klass
    return None


def drop_foreign_docstrings(app, what, name, obj, options, lines):
    """``autodoc-process-docstring`` handler: see the module docstring.

    Also: a module constant without a ``#:`` comment would show the docstring of its *type*
    (``dict``'s, say); it shows nothing instead.
    """
    if not _ours(name):
        return
    if what in ("data", "attribute") and lines and not callable(obj):
        type_doc = getattr(type(obj), "__doc__", None)
        type_doc = type_doc.strip().splitlines() if isinstance(type_doc, str) else []
        if type_doc and getattr(obj, "__doc__", None) == type(obj).__doc__ and \
                lines[0].strip() == type_doc[0].strip():
            lines[:] = []
            return
    if what not in ("method", "attribute", "property"):
        return
    foreign = _inherited_from_outside(name)
    if foreign is not None and lines:
        attr = name.rsplit(".", 1)[-1]
        lines[:] = [f"As ``{foreign.__module__}.{foreign.__qualname__}.{attr}``; see its "
                    "documentation.", ""]


def drop_thebe(app):
    """``builder-inited`` handler: disconnect sphinx_thebe's script injection (see above)."""
    for event in ("env-before-read-docs", "doctree-resolved"):
        for listener in list(app.events.listeners.get(event, [])):
            if getattr(listener.handler, "__module__", "") == "sphinx_thebe":
                app.disconnect(listener.id)


_IMG_RE = re.compile(r'(<a\b[^>]*>\s*)?(<img\b[^>]*\bsrc="([^"]+\.(?:png|jpe?g|svg))"[^>]*>)',
                     re.I)


def link_images(app, pagename, templatename, context, doctree) -> None:
    """Make every picture of a page a link to its full-size file.

    Wide figures are shown at the text width; a click opens them at full size. Images already
    inside a link (Sphinx's own scaled-image links) are left as they are.
    """
    body = context.get("body")
    if not body:
        return

    def wrap(match):
        if match.group(1):
            return match.group(0)
        return (f'<a class="crm-zoom reference internal image-reference" '
                f'href="{match.group(3)}" title="open the full-size image">{match.group(2)}</a>')

    context["body"] = _IMG_RE.sub(wrap, body)


#: what a hand-written page writes where the repository's URL goes (``run.md``'s clone command)
REPOSITORY_PLACEHOLDER = "REPOSITORY-URL"


def fill_repository(app, docname, source):
    """Replace :data:`REPOSITORY_PLACEHOLDER` with the configured repository URL (the theme's
    ``repository_url``, which ``scripts/build_book.py`` takes from pyproject's
    ``[project.urls]``), so that the URL is declared in one place."""
    url = (app.config.html_theme_options or {}).get("repository_url") or ""
    if url and REPOSITORY_PLACEHOLDER in source[0]:
        source[0] = source[0].replace(REPOSITORY_PLACEHOLDER, url.rstrip("/"))


def setup(app):
    app.connect("builder-inited", drop_thebe)
    app.connect("source-read", fill_repository)
    app.connect("html-page-context", link_images)
    app.connect("missing-reference", resolve_ours, priority=900)
    app.connect("autodoc-process-docstring", drop_foreign_docstrings)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
