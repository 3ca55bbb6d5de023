"""Only the user's own page drives the lab: an Origin, Host and token check in front of viser.

viser (1.1) serves its page and its websocket from one ``websockets`` server and checks neither the
``Origin`` of a websocket nor the ``Host`` of a request, so any web page the user visits could open
``ws://127.0.0.1:8080`` and press every button. This module does what Jupyter's server does:

- a websocket whose ``Origin`` is not the lab's own address (the scheme, host and port the page was
  loaded from, with a host the lab answers to) is refused with HTTP 403; a handshake without an
  ``Origin`` (not a browser: a script the user runs) is let through. ``allow_origins`` (the app's
  ``--allow-origin``) adds origins for the rare user who embeds the lab elsewhere;
- a request whose ``Host`` is not a name of the address the lab is bound to is refused (DNS
  rebinding: an attacker's name resolving to 127.0.0.1 reaches the port, but its requests carry the
  attacker's name). Bound to a loopback address, the lab answers to ``127.0.0.1``, ``localhost``
  and ``[::1]``; bound to one other address, to that address too; bound to every interface
  (``0.0.0.0``, ``::``), to any name (a token guards it then);
- listening on anything but loopback, every request needs the token of the printed URL
  (``http://HOST:PORT/?token=...``): the page's request carries it in the query, and its answer
  sets it as an HttpOnly, SameSite=Strict cookie that the page's further requests and its
  websocket carry.

The adapter: viser calls ``websockets.asyncio.server.serve(..., process_request=...)`` in its
server thread while ``ViserServer()`` waits for it. :func:`install` gives viser's module (only
that module) a view of ``websockets`` whose ``serve`` wraps ``process_request`` with the
:class:`Guard` handed to :func:`guarding` by the thread creating the server; a server created
outside :func:`guarding` is served as viser would serve it.
"""

from __future__ import annotations

import contextlib
import hmac
import http
import ipaddress
import secrets
import threading
import urllib.parse

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
COOKIE = "foamlab_token"
ANY_INTERFACE = ("0.0.0.0", "::", "")


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _host_name(netloc: str) -> str:
    """The host of ``host[:port]`` (``[v6]:port`` too), lower case, without brackets."""
    netloc = netloc.strip().lower()
    if netloc.startswith("["):
        return netloc[1:netloc.find("]")] if "]" in netloc else netloc[1:]
    return netloc.rsplit(":", 1)[0] if netloc.count(":") == 1 else netloc


class Guard:
    """The checks for one lab's server. ``host``: the address it is bound to; ``allow_origins``:
    further origins a websocket may come from (``scheme://host[:port]``); ``token``: required of
    every request when given (:func:`Guard.for_host` makes one off loopback)."""

    def __init__(self, host: str, allow_origins=(), token: str | None = None):
        self.host = host
        self.token = token
        self.allow_origins = {o.rstrip("/").lower() for o in allow_origins}
        names = set(LOOPBACK_NAMES)
        if host in ANY_INTERFACE:
            names = None  # any name: the token guards the lab
        else:
            names.add(host.lower())
        self.names = names
        self.refused = 0

    @classmethod
    def for_host(cls, host: str, allow_origins=()) -> Guard:
        return cls(host, allow_origins, None if is_loopback(host) else secrets.token_urlsafe(24))

    # --------------------------------------------------------------------------- the checks
    def refusal(self, request) -> str | None:
        """Why ``request`` (a ``websockets.http11.Request``) is refused, or None."""
        headers = request.headers
        hosts = headers.get_all("Host")
        if len(hosts) != 1:
            return "a request needs exactly one Host header"
        host = hosts[0]
        if self.names is not None and _host_name(host) not in self.names:
            return f"Host {host!r} is not this lab's address"
        if self.token is not None and not self._has_token(request):
            return "this lab needs the token of the URL it printed (open that URL)"
        if any(u.lower() == "websocket" for u in headers.get_all("Upgrade")):
            origins = headers.get_all("Origin")
            if len(origins) > 1:
                return "a websocket needs at most one Origin header"
            if origins and not self._origin_ok(origins[0], host):
                return f"Origin {origins[0]!r} may not drive this lab (see --allow-origin)"
        return None

    def _origin_ok(self, origin: str, host: str) -> bool:
        o = origin.rstrip("/").lower()
        if o in self.allow_origins:
            return True
        u = urllib.parse.urlsplit(o)
        # the page's own address: the same host and port as the request, a name the lab answers to
        return (u.scheme in ("http", "https") and u.netloc == host.strip().lower()
                and (self.names is None or _host_name(u.netloc) in self.names))

    def _query_token(self, request) -> str | None:
        q = urllib.parse.parse_qs(urllib.parse.urlsplit(request.path).query)
        return q.get("token", [None])[0]

    def _has_token(self, request) -> bool:
        given = self._query_token(request)
        if given is None:
            for part in ";".join(request.headers.get_all("Cookie")).split(";"):
                k, _, v = part.strip().partition("=")
                if k == COOKIE:
                    given = v
        return given is not None and hmac.compare_digest(given.encode(), self.token.encode())

    # ---------------------------------------------------------------------- the adapter
    def wrap(self, inner):
        """A ``process_request`` that checks first, then hands over to ``inner`` (viser's)."""

        def process_request(connection, request):
            why = self.refusal(request)
            if why is not None:
                self.refused += 1
                return connection.respond(http.HTTPStatus.FORBIDDEN, f"foamlab: refused: {why}\n")
            response = inner(connection, request) if inner is not None else None
            if response is not None and self.token is not None and self._query_token(request):
                response.headers["Set-Cookie"] = (f"{COOKIE}={self.token}; HttpOnly; SameSite=Strict; "
                                                  "Path=/")
            return response

        return process_request


_creating = threading.Lock()  # one guarded server created at a time
_state = {"guard": None, "installed": False}


class _View:
    """``obj`` with some attributes replaced (the rest looked up on it)."""

    def __init__(self, obj, **replaced):
        self._obj, self._replaced = obj, replaced

    def __getattr__(self, name):
        if name in self._replaced:
            return self._replaced[name]
        return getattr(self._obj, name)


def install() -> None:
    """Give viser's server module a ``websockets`` whose ``asyncio.server.serve`` guards the
    servers created inside :func:`guarding` (once a process; other modules see the real one)."""
    if _state["installed"]:
        return
    import websockets.asyncio.server as ws_server
    from viser.infra import _infra

    real = _infra.websockets
    real_serve = ws_server.serve

    def serve(handler, *args, process_request=None, **kw):
        guard = _state["guard"]
        if guard is not None:
            process_request = guard.wrap(process_request)
        return real_serve(handler, *args, process_request=process_request, **kw)

    server_view = _View(ws_server, serve=serve)
    asyncio_view = _View(real.asyncio, server=server_view)
    _infra.websockets = _View(real, asyncio=asyncio_view)
    _state["installed"] = True


@contextlib.contextmanager
def guarding(guard: Guard):
    """Servers created by this thread inside the block get ``guard`` (``ViserServer()`` returns
    only once its server runs, so the server thread reads it while the block holds)."""
    install()
    with _creating:
        _state["guard"] = guard
        try:
            yield guard
        finally:
            _state["guard"] = None
