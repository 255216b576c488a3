"""The HTML pages: ``report.html``, ``view.html`` and ``sweep.html`` from the jinja2 templates in
``robotpolish/outputs/templates/`` (``base.html`` holds the shared page head and CSS; each page
extends it). Every value is autoescaped; the one trusted text is meshcat's viewer script, which
``view.html`` embeds as it is."""

from __future__ import annotations

import functools

import jinja2


@functools.cache
def _environment() -> jinja2.Environment:
    return jinja2.Environment(loader=jinja2.PackageLoader("robotpolish.outputs", "templates"),
                              autoescape=True, undefined=jinja2.StrictUndefined, keep_trailing_newline=True)


def render_page(template: str, **context) -> str:
    """The text of the page ``template`` (a file name in ``templates/``) with ``context``'s values."""
    return _environment().get_template(template).render(**context)
