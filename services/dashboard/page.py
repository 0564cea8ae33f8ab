"""The one page both the live dashboard and the static viewer serve: HTML, style and script in one file.

`page/` holds index.html, style.css and app.js; `render` inlines the last two and the page's settings
(and, for the viewer, the run's data), so a viewer's index.html needs nothing but its pictures.
"""

from __future__ import annotations

import json
import math
from importlib.resources import files
from typing import Any

PAGE = files("tsnav.services.dashboard") / "page"


def json_safe(value: Any) -> Any:
    """`value` with every non-finite float as None: JSON has no NaN, and one must not break a page."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def _embedded(value: Any) -> str:
    """JSON that is inert inside a <script> element: no `<`, `>` or `&` in it can end the element or
    switch the HTML parser's script states (`<!--<script`), since each is written as a \\u escape."""
    text = json.dumps(json_safe(value), ensure_ascii=False, allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def render(settings: dict[str, Any], data: dict[str, Any] | None = None) -> str:
    """The page, with `settings` (mode, title, where pictures are) and, for a static page, `data`."""
    html = (PAGE / "index.html").read_text()
    return (
        html.replace("/*STYLE*/", (PAGE / "style.css").read_text())
        .replace("/*SCRIPT*/", (PAGE / "app.js").read_text())
        .replace("/*SETTINGS*/null", _embedded(settings))
        .replace("/*DATA*/null", _embedded(data))
    )
