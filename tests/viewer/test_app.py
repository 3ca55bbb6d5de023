"""``python app.py``: flags, the default host, a bad preset, Ctrl-C."""

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import wait_until

ROOT = Path(__file__).resolve().parents[2]


def run_app(*args, timeout=60):
    return subprocess.run([sys.executable, str(ROOT / "app.py"), *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


@pytest.mark.parametrize("args, says", [
    (["--port", "abc"], "--port: must be a whole number from 0 to 65535"),
    (["--port", "70000"], "--port: must be a whole number from 0 to 65535"),
    (["--bogus"], "unrecognized arguments: --bogus"),
])
def test_bad_flags_exit_2(args, says):
    r = run_app(*args)
    assert r.returncode == 2 and says in r.stderr


def test_bad_preset_exits_2(presets):
    r = run_app("--preset", str(presets / "bad.json"), "--port", "0")
    assert r.returncode == 2 and "foam.k_air" in r.stderr


def test_serves_locally_and_stops_on_ctrl_c(presets, tmp_path):
    out = tmp_path / "out.txt"
    with open(out, "w") as f:
        p = subprocess.Popen([sys.executable, str(ROOT / "app.py"), "--preset",
                              str(presets / "small.json"), "--port", "0"], stdout=f,
                             stderr=subprocess.STDOUT, cwd=tmp_path, text=True)
    try:
        wait_until(lambda: "ready" in out.read_text(), timeout=120, what="the app to start")
        text = out.read_text()
        assert "http://127.0.0.1:" in text and "WARNING" not in text
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=30) == 0
    finally:
        if p.poll() is None:
            p.kill()
    text = out.read_text()
    assert "stopping" in text
    # every one of foamlab's console lines is a line of its own (issue 16: "...cache)foamlab: open")
    ours = [line for line in text.splitlines() if "foamlab:" in line]
    assert ours and all(line.startswith("foamlab:") and line.count("foamlab:") == 1 for line in ours), ours
    assert any(line.startswith("foamlab: open http://127.0.0.1:") for line in ours)
