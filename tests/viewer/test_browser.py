"""End to end in a real browser: Debian's chromium driven by the PyPI playwright package.

Never ``playwright install`` (it downloads its own browser): ``apt-get install chromium`` and
``pip install playwright``. Skipped, with the reason, when either is missing. Software WebGL on two
cores is slow, so the scene is small (50 bubbles, 20 faces each, no shadows, small viewport).
"""

import contextlib
import shutil
import tempfile
import time

import pytest

from .conftest import in_view, wait_until

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
try:
    from playwright.sync_api import sync_playwright
except ImportError:  # pragma: no cover - depends on the machine
    sync_playwright = None

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)"),
    pytest.mark.skipif(sync_playwright is None, reason="playwright is not installed (pip install playwright)"),
]

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@contextlib.contextmanager
def browser(width=800, height=600):
    """A fresh headless chromium (its own profile) with a ``width`` x ``height`` viewport."""
    with tempfile.TemporaryDirectory() as profile, sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, headless=True,
                                                   args=ARGS, viewport={"width": width, "height": height})
        # the suite runs in two processes (README): beside the other one's tests this chromium draws
        # its 3D view in software on the same 2 cores, and a click can wait past playwright's 30 s
        ctx.set_default_timeout(120_000)
        try:
            yield ctx
        finally:
            ctx.close()


def foam_in_view(lab, client) -> bool:
    """The newest frame's foam centre lies inside ``client``'s camera view (its reported pose,
    vertical fov and aspect)."""
    import numpy as np

    cam = client.camera
    c = lab.wait_for_frame().state.positions.mean(axis=0)
    return bool(in_view(c, cam.position, cam.look_at, cam.up_direction, np.degrees(cam.fov), cam.aspect)[0])


def slider_input(page, label):
    uuid = page.evaluate("t => [...document.querySelectorAll('label')].find("
                         "e => e.textContent.trim() === t)?.getAttribute('for')", label)
    assert uuid, f"no control labelled {label!r} on the page"
    return page.locator(f"[id='{uuid}']").locator("xpath=following-sibling::*//input").first


def test_browser_slider_render_and_tabs(make_lab):
    lab = make_lab()
    with browser() as ctx:
        page = ctx.new_page()
        page.goto(lab.url)
        render = page.get_by_role("button", name="Render")
        render.wait_for(timeout=60_000)

        # Move a slider by typing into the number box beside it.
        box = slider_input(page, "k_r repulsion")
        box.fill("2.5")
        box.press("Enter")
        wait_until(lambda: lab.scene.foam.k_r == 2.5, what="the slider to reach the lab")
        wait_until(lambda: lab.simulator.scene.foam.k_r == 2.5, what="k_r in the simulator")

        # A second tab sees the same simulation; closing it leaves the server running.
        other = ctx.new_page()
        other.goto(lab.url)
        other.get_by_role("button", name="Render").wait_for(timeout=60_000)
        wait_until(lambda: len(lab.server.get_clients()) == 2, what="two clients")
        other.close()
        wait_until(lambda: len(lab.server.get_clients()) == 1, what="the tab to close")

        # Render from this browser's camera; the picture appears in the panel.
        render.click()
        page.locator("img[src^='blob:']").first.wait_for(timeout=90_000)
        assert lab.render_result is not None
        sent = lab.frames_sent
        wait_until(lambda: lab.frames_sent > sent, what="frames after the render")

        # Record a short clip from the panel; the video plays in the panel.
        for key, v in {"seconds": 0.08, "width": 32, "height": 24, "samples": 1}.items():
            lab.panel.record_fields[key].value = v
        page.get_by_text("Record a clip").click()
        page.get_by_role("button", name="Record", exact=True).click()
        page.locator("video[src^='data:video/mp4']").first.wait_for(timeout=180_000)
        assert lab.record_result is not None and lab.record_result.frames == 2
    assert lab.sim.alive and lab.wait_for_frame(lab.wait_for_frame().seq, timeout=30) is not None


def test_browser_off_loopback_opens_with_the_printed_url_only(make_lab):
    """Listening on every interface, the printed URL (its token) opens a working page; the same
    address without the token gets the refusal, and no client connects."""
    lab = make_lab(host="0.0.0.0")
    url = lab.url.replace("0.0.0.0", "127.0.0.1")
    with browser() as ctx:
        page = ctx.new_page()
        resp = page.goto(f"http://127.0.0.1:{lab.port}/")
        assert resp.status == 403 and "token" in page.content()
        assert len(lab.server.get_clients()) == 0
        page.goto(url)
        page.get_by_role("button", name="Render").wait_for(timeout=60_000)
        wait_until(lambda: len(lab.server.get_clients()) == 1, what="the page to connect")


def test_browser_render_shows_the_picture_large(make_lab):
    """In a 1400x900 window an 800x630 render is shown at least 600 pixels wide (the floating
    picture window over the 3D view); its Close button brings the live view back."""
    lab = make_lab()
    lab.panel.render_fields["width"].value = 800
    lab.panel.render_fields["height"].value = 630
    with browser(1400, 900) as ctx:
        page = ctx.new_page()
        page.goto(lab.url)
        button = page.get_by_role("button", name="Render")
        button.wait_for(timeout=60_000)
        opened = time.monotonic()
        wait_until(lambda: lab.shader_ready_seconds is not None, timeout=180, what="the shader")
        # after the page has been open a while, its 3D view still holds the foam
        time.sleep(max(0.0, 10.0 - (time.monotonic() - opened)))
        assert foam_in_view(lab, next(iter(lab.server.get_clients().values())))
        t0 = time.monotonic()
        button.click()
        wait_until(lambda: lab.render_result is not None, timeout=120, what="the render")
        print(f"first Render, {time.monotonic() - opened:.0f} s after the page opened: picture "
              f"{time.monotonic() - t0:.2f} s after the click (800x630, {lab.render_result.job.samples} spp; "
              "this headless chromium draws the 3D view in software WebGL on the same cores)")
        widths = []

        def widest():
            widths[:] = page.evaluate("() => [...document.querySelectorAll('img[src^=\"blob:\"]')]"
                                      ".map(e => e.getBoundingClientRect().width)")
            return max(widths, default=0) >= 600

        wait_until(widest, timeout=30, what="a large picture")
        print(f"picture widths on the page: {[round(w) for w in widths]} px")
        page.get_by_role("button", name="Close: back to the live view").click()
        wait_until(lambda: not lab.panel.picture_window.visible, what="Close")


def test_browser_reload_keeps_the_simulation_and_the_panel(make_lab):
    """Reloading the page loses nothing: the simulation goes on from where it was (no restart, time
    keeps growing), with its parameters and accuracy, and the new page's panel shows them. The lab
    here starts over for its first browser, as the app's does; a reload is not a first browser."""
    lab = make_lab(restart_for_first_client=True)
    with browser() as ctx:
        page = ctx.new_page()
        page.goto(lab.url)
        page.get_by_role("button", name="Render").wait_for(timeout=60_000)
        wait_until(lambda: lab.wait_for_frame().generation == 1, what="the first browser's restart")
        box = slider_input(page, "k_r repulsion")
        box.fill("2.5")
        box.press("Enter")
        page.get_by_label("Accuracy", exact=True).click()
        page.get_by_role("option", name="accurate").click()
        wait_until(lambda: lab.simulator.scene.foam.k_r == 2.5 and lab.simulator.scene.accuracy == "accurate",
                   what="the changes to reach the simulator")
        before = lab.wait_for_frame().state.time
        page.reload()
        page.get_by_role("button", name="Render").wait_for(timeout=60_000)
        assert slider_input(page, "k_r repulsion").input_value() == "2.5"
        assert page.get_by_label("Accuracy", exact=True).input_value() == "accurate"
        frame = wait_until(lambda: lab.wait_for_frame().state.time > before + 0.1 and lab.wait_for_frame(),
                           what="the simulation to go on")
        assert frame.generation == 1  # not restarted by the reload
        assert lab.simulator.scene.foam.k_r == 2.5 and lab.simulator.scene.accuracy == "accurate"


def test_browser_ctrl_click_sets_focus_and_a_drag_still_orbits(make_lab):
    """Ctrl+click on the foam sets the Render folder's Focus (the lab's scene click callback,
    filtered on the modifier); a plain drag afterwards still turns the view (the callback leaves
    the orbit controls alone)."""
    import numpy as np

    lab = make_lab()
    with browser() as ctx:
        page = ctx.new_page()
        page.goto(lab.url)
        page.get_by_role("button", name="Render").wait_for(timeout=60_000)
        client = wait_until(lambda: next(iter(lab.server.get_clients().values()), None), what="the client")
        wait_until(lambda: foam_in_view(lab, client), timeout=60, what="the foam in view")
        canvas = page.locator("canvas").first
        box = canvas.bounding_box()
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        assert lab.panel.render_focus.value == "auto"
        page.mouse.move(cx, cy)
        page.keyboard.down("Control")
        page.mouse.down()
        page.mouse.up()
        page.keyboard.up("Control")
        wait_until(lambda: lab.panel.render_focus.value != "auto", timeout=60, what="Focus from the click")
        focus = float(lab.panel.render_focus.value)
        look = np.linalg.norm(np.subtract(client.camera.look_at, client.camera.position))
        assert 0 < focus < 2 * look  # on the foam, about where the view turns
        before = np.array(client.camera.position, float)
        page.mouse.move(cx, cy)
        page.mouse.down()
        for k in range(1, 11):
            page.mouse.move(cx + 15 * k, cy + 3 * k)
        page.mouse.up()
        wait_until(lambda: np.linalg.norm(np.array(client.camera.position, float) - before) > 1e-3 * look,
                   timeout=60, what="the drag to turn the view")
        page.mouse.move(cx, cy)  # a plain click sets no focus either (the Ctrl filter)
        page.mouse.down()
        page.mouse.up()
        time.sleep(5)
        assert lab.panel.render_focus.value == f"{focus:.4g}"  # neither the drag nor the click
