"""The one page both the live dashboard and the static viewer serve: HTML, style and script in one file.

`page/` holds index.html, style.css and app.js; `render` inlines the last two and the page's settings
(and, for the viewer, the run's data), so a viewer's index.html needs nothing but its pictures.
"""

from __future__ import annotations

import json
from importlib.resources import files
from typing import Any

PAGE = files("tsnav.services.dashboard") / "page"


def _embedded(value: Any) -> str:
    """JSON that is safe inside a <script> element (no `</script>` can close it early)."""
    return json.dumps(value, ensure_ascii=False, allow_nan=False).replace("</", "<\\/")


def render(settings: dict[str, Any], data: dict[str, Any] | None = None) -> str:
    """The page, with `settings` (mode, title, where pictures are) and, for a static page, `data`."""
    html = (PAGE / "index.html").read_text()
    return (
        html.replace("/*STYLE*/", (PAGE / "style.css").read_text())
        .replace("/*SCRIPT*/", (PAGE / "app.js").read_text())
        .replace("/*SETTINGS*/null", _embedded(settings))
        .replace("/*DATA*/null", _embedded(data))
    )
