"""A tiny reverse proxy that makes several llama.cpp engines one OpenAI-compatible endpoint.

Each engine completes one request at a time, so every request goes to the engine with the fewest in
flight: N engines serve N completions at once. Among idle engines the first wins, so requests one
after another stay on one engine, which reuses the prompt prefix it evaluated last (a conversation's
turns). Method, path, query, headers (less hop-by-hop ones) and body are forwarded, and the engine's
status, headers and body streamed back as they come (server-sent events included).
`GET /tsnav/engines` lists each engine's counts. It runs on a thread of the service (uvicorn with its
own event loop), so the service watches it like an engine.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import asdict, dataclass

import httpx2
import uvicorn
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, StreamingResponse
from starlette.routing import Route
from starlette.types import Receive, Scope, Send

from tsnav.services.llm.core import EngineFailed

HOP_BY_HOP = frozenset(
    {"connection", "keep-alive", "proxy-authenticate", "proxy-authorization", "te", "trailer", "trailers"}
    | {"transfer-encoding", "upgrade"}
)
NOT_FORWARDED = HOP_BY_HOP | {"host", "content-length"}  # the upstream request gets its own


@dataclass
class Upstream:
    url: str
    in_flight: int = 0
    served: int = 0


class Balancer:
    """Least-busy choice among the engines; used on the proxy's event loop only, so it needs no lock."""

    def __init__(self, urls: list[str]):
        self.upstreams = [Upstream(u) for u in urls]

    def acquire(self) -> Upstream:
        """The engine with the fewest requests in flight (the first among equals), now one busier."""
        upstream = min(self.upstreams, key=lambda u: u.in_flight)
        upstream.in_flight += 1
        return upstream

    def release(self, upstream: Upstream) -> None:
        """Marks one request to this engine done (served)."""
        upstream.in_flight -= 1
        upstream.served += 1

    def snapshot(self) -> list[dict]:
        """Each engine's URL and counts, for `GET /tsnav/engines`."""
        return [asdict(u) for u in self.upstreams]


class Forward:
    """The ASGI app behind every path but /tsnav/engines: one request to one engine, streamed back."""

    def __init__(self, balancer: Balancer):
        self.balancer = balancer
        self.client: httpx2.AsyncClient | None = None  # opened and closed with the app (lifespan)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Sends the request to the least busy engine and streams its reply back, hop-by-hop headers left
        out; a 502 if the engine cannot be reached."""
        assert self.client is not None
        request = Request(scope, receive)
        upstream = self.balancer.acquire()
        try:  # released once the body has been streamed, however the exchange ends
            path, query = scope.get("raw_path") or scope["path"].encode(), scope["query_string"]
            url = upstream.url + (path + b"?" + query if query else path).decode("latin-1")
            headers = [
                (k, v) for k, v in request.headers.raw if k.decode("latin-1").lower() not in NOT_FORWARDED
            ]
            outgoing = self.client.build_request(
                request.method, url, headers=headers, content=await request.body()
            )
            try:
                reply = await self.client.send(outgoing, stream=True)
            except httpx2.TransportError as exc:
                error = {"error": {"message": f"engine {upstream.url} unreachable: {exc}", "type": "proxy"}}
                await JSONResponse(error, status_code=502)(scope, receive, send)
                return
            try:
                back = [(k, v) for k, v in reply.headers.raw if k.decode("latin-1").lower() not in HOP_BY_HOP]
                response = StreamingResponse(reply.aiter_raw(), status_code=reply.status_code)
                response.raw_headers = back
                await response(scope, receive, send)
            finally:
                await reply.aclose()
        finally:
            self.balancer.release(upstream)


def proxy_app(balancer: Balancer) -> Starlette:
    """The Starlette app: `/tsnav/engines` lists the counts, every other path is forwarded to an engine."""
    forward = Forward(balancer)

    @asynccontextmanager
    async def lifespan(_app: Starlette) -> AsyncIterator[None]:
        async with httpx2.AsyncClient(timeout=httpx2.Timeout(None, connect=5.0), trust_env=False) as client:
            forward.client = client
            yield

    async def engines(_request: Request) -> JSONResponse:
        return JSONResponse(balancer.snapshot())

    routes = [Route("/tsnav/engines", engines), Route("/{path:path}", forward)]
    return Starlette(routes=routes, lifespan=lifespan)


class ProxyServer:
    """The proxy on host:port, served by uvicorn on a thread of its own."""

    def __init__(self, engine_urls: list[str], host: str, port: int):
        self.where = f"{host}:{port}"
        logging.getLogger("httpx2").setLevel(logging.WARNING)  # the engines already log every request
        config = uvicorn.Config(
            proxy_app(Balancer(engine_urls)), host=host, port=port, log_level="warning", access_log=False
        )
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, name="llm-proxy", daemon=True)
        self.thread.start()

    def check(self) -> None:
        """EngineFailed if the proxy stopped (a port already taken ends uvicorn at once)."""
        if not self.thread.is_alive():
            raise EngineFailed(f"the proxy on {self.where} stopped (is the port taken? its log says why)")

    def stop(self) -> None:
        """Asks uvicorn to exit and waits for its thread (5 s at most)."""
        self.server.should_exit = True
        self.thread.join(timeout=5.0)
