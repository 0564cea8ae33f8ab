"""The dashboard's web server (Starlette on uvicorn): the page, its pushed updates and its pictures.

Starlette because it is small and serves a streaming response (server-sent events) with no extra
package; the page updates from `/stream` as the board changes, at most `push_hz` times a second, each
push holding only what changed, so a slow page misses intermediate states, never the latest one.
"""

from __future__ import annotations

import asyncio
import json
import threading
from collections.abc import AsyncIterator

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import Route

from tsnav.services.dashboard.core import Board
from tsnav.services.dashboard.page import json_safe, render

NO_STORE = {"Cache-Control": "no-store"}
LIVE_SETTINGS = {"mode": "live", "map": "map/{scene}.png", "frame": "frame/{episode}.jpg?n={picture}"}


def make_app(board: Board, push_hz: float, stopping: threading.Event) -> Starlette:
    """The dashboard's routes over `board`; open streams end when `stopping` is set."""

    async def index(_: Request) -> HTMLResponse:
        settings = {**LIVE_SETTINGS, "title": f"tsnav dashboard: {board.namespace}"}
        return HTMLResponse(render(settings), headers=NO_STORE)

    async def stream(request: Request) -> StreamingResponse:
        async def pushes() -> AsyncIterator[str]:
            since = -1
            while not stopping.is_set() and not await request.is_disconnected():
                if board.version != since:
                    since, state = board.changes(since)
                    yield f"event: state\ndata: {json.dumps(json_safe(state), allow_nan=False)}\n\n"
                await asyncio.sleep(1.0 / push_hz)

        return StreamingResponse(pushes(), media_type="text/event-stream", headers=NO_STORE)

    async def frame(request: Request) -> Response:
        jpeg = board.frame(request.path_params["episode"])
        if jpeg is None:
            return Response("no panorama of this episode yet", 404, media_type="text/plain")
        return Response(jpeg, media_type="image/jpeg", headers={"Cache-Control": "private, max-age=60"})

    async def house_map(request: Request) -> Response:
        png = board.map_png(request.path_params["scene"])
        if png is None:
            return Response("no map of this house here", 404, media_type="text/plain")
        return Response(png, media_type="image/png")

    async def state(_: Request) -> JSONResponse:
        return JSONResponse(json_safe(board.changes(-1)[1]), headers=NO_STORE)

    return Starlette(
        routes=[
            Route("/", index),
            Route("/stream", stream),
            Route("/state", state),
            Route("/frame/{episode}.jpg", frame),
            Route("/map/{scene}.png", house_map),
        ]
    )
