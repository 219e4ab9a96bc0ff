"""HTML pages of a run and of a study, rendered from Jinja2 templates (docs/outputs.md, "The
pages").

    write_page(out, "report.html", "run.html", report=report, page=...)   # one run
    write_page(out, "index.html", "study.html", study=...)                # one study

Every page is self-contained and offline: the style sheet is inlined, nothing comes from a
network, and every link and image is a path relative to the page's own folder. The templates
ship inside the package (`lbcs_mujoco/report/pages/templates/`) and are read through importlib, so a
wheel renders them from any directory. Values are escaped (autoescape); numbers are shown by
the `num` filter (4 significant digits), nested dicts as nested tables (the `value` macro).
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import jinja2

from ...outputs import OutputDir, atomic_write_file


@cache
def environment() -> jinja2.Environment:
    """The package's template environment (autoescaped, strict about undefined names)."""
    env = jinja2.Environment(loader=jinja2.PackageLoader("lbcs_mujoco.report.pages", "templates"),
                             autoescape=jinja2.select_autoescape(("html",)),
                             undefined=jinja2.StrictUndefined, trim_blocks=True,
                             lstrip_blocks=True, keep_trailing_newline=True)
    env.filters["num"] = num
    env.tests["mapping"] = lambda value: isinstance(value, dict)
    env.tests["sequence_of_scalars"] = _scalar_list
    env.tests["sequence_of_mappings"] = lambda value: isinstance(value, list) and bool(value) \
        and all(isinstance(item, dict) for item in value)
    return env


def num(value: Any) -> str:
    """A cell's text: yes/no for booleans, 4 significant digits for floats, '-' for None."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    return str(value)


def _scalar_list(value: Any) -> bool:
    return isinstance(value, list) and all(not isinstance(item, (dict, list)) for item in value)


def render(template: str, **context: Any) -> str:
    """The page `template` rendered with `context`."""
    return environment().get_template(template).render(**context)


def write_page(out: OutputDir, name: str, template: str, **context: Any) -> str:
    """Render `template` into `out/name` atomically; returns `name`."""
    text = render(template, **context)
    atomic_write_file(out.file(name), lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return name
