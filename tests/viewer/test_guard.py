"""Only the lab's own page drives it (foamlab/viewer/guard.py): a websocket from a foreign Origin, a
request with a foreign Host, or (off loopback) one without the printed URL's token is refused with
HTTP 403; the lab's own page, and scripts that send no Origin, still connect."""

import http.client
import socket
import urllib.parse

import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from foamlab.viewer.guard import Guard


def handshake(port, origin=None, host=None, path="/", cookie=None):
    """Open the lab's websocket on 127.0.0.1 as a browser would (its subprotocol, the given Origin,
    and ``host`` as the Host header, as a page of that name would send); the HTTP status of the
    handshake: 101 accepted, else the refusal's."""
    headers = {"Cookie": cookie} if cookie is not None else {}
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    try:
        with connect(f"ws://{host or f'127.0.0.1:{port}'}{path}", sock=sock, origin=origin,
                     additional_headers=headers, subprotocols=["viser-v1.1.1"], open_timeout=10):
            return 101
    except InvalidStatus as e:
        return e.response.status_code


def get(port, path="/", host=None):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    c.putrequest("GET", path, skip_host=host is not None)
    if host is not None:
        c.putheader("Host", host)
    c.endheaders()
    r = c.getresponse()
    body = r.read()
    c.close()
    return r.status, r.getheader("Set-Cookie"), body


def test_a_foreign_origin_is_refused_and_the_own_page_connects(make_lab):
    lab = make_lab()
    port = lab.port
    assert lab.url == f"http://127.0.0.1:{port}"  # loopback: no token
    assert handshake(port, origin="http://evil.example") == 403
    assert handshake(port, origin=f"http://evil.example:{port}") == 403
    assert handshake(port, origin=f"http://127.0.0.1:{port}") == 101  # the lab's own page
    assert handshake(port, origin=f"http://localhost:{port}", host=f"localhost:{port}") == 101
    assert handshake(port) == 101  # no Origin: not a browser page (a script of the user's)
    assert lab.guard.refused == 2


def test_a_foreign_host_is_refused_dns_rebinding(make_lab):
    lab = make_lab()
    port = lab.port
    status, _, body = get(port, host=f"attacker.example:{port}")
    assert status == 403 and b"Host" in body
    assert handshake(port, origin=f"http://attacker.example:{port}", host=f"attacker.example:{port}") == 403
    status, _, body = get(port)
    assert status == 200 and b"<html" in body.lower()


def test_allow_origin_lets_a_named_page_in(make_lab):
    lab = make_lab(allow_origins=["https://my.notebook.example:8888"])
    assert handshake(lab.port, origin="https://my.notebook.example:8888") == 101
    assert handshake(lab.port, origin="https://other.example") == 403


def test_off_loopback_every_request_needs_the_token(make_lab):
    lab = make_lab(host="0.0.0.0")
    port, token = lab.port, lab.guard.token
    assert token and lab.url == f"http://0.0.0.0:{port}/?token={token}"
    status, cookie, _ = get(port)
    assert status == 403
    assert handshake(port, origin=f"http://127.0.0.1:{port}") == 403
    assert get(port, "/?token=wrong")[0] == 403
    status, cookie, _ = get(port, f"/?token={urllib.parse.quote(token)}")
    assert status == 200 and cookie.startswith(f"foamlab_token={token};") and "HttpOnly" in cookie
    # the page's websocket carries the cookie (same origin); a foreign page's would be refused still
    assert handshake(port, origin=f"http://127.0.0.1:{port}", cookie=f"foamlab_token={token}") == 101
    assert handshake(port, origin="http://evil.example", cookie=f"foamlab_token={token}") == 403


@pytest.mark.parametrize("host, token", [("127.0.0.1", False), ("localhost", False), ("::1", False),
                                         ("0.0.0.0", True), ("192.168.1.7", True)])
def test_token_only_off_loopback(host, token):
    assert (Guard.for_host(host).token is not None) == token


def test_the_app_refuses_a_malformed_allow_origin():
    import subprocess
    import sys
    from pathlib import Path

    app = Path(__file__).resolve().parents[2] / "app.py"
    r = subprocess.run([sys.executable, str(app), "--allow-origin", "evil.example"], capture_output=True,
                       text=True, timeout=60, check=False)
    assert r.returncode == 2 and "--allow-origin" in r.stderr
