"""A rendered pair video plays to its end in headless Chromium (Debian's build plays H.264): served over
HTTP from 127.0.0.1, muted, autoplaying, with its poster; ``ended`` must fire."""

from __future__ import annotations

import functools
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

import pytest
from browser_support import chromium

from motion.walker import generate_walker
from renderer.avatar import default_avatar
from renderer.clips import render_pair
from renderer.scene import RenderSettings
from renderer.video import probe

pytestmark = [pytest.mark.browser, pytest.mark.render]
PAGE = """<!doctype html><meta charset="utf-8"><title>pair</title>
<video id="v" src="pair.mp4" poster="pair.png" muted autoplay playsinline preload="auto"></video>
<script>
  const v = document.getElementById('v');
  window.events = [];
  for (const name of ['loadedmetadata', 'playing', 'ended', 'error']) {
    v.addEventListener(name, () => window.events.push(name));
  }
</script>"""


class _QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:
        pass


@pytest.fixture
def site(tmp_path):
    avatar = default_avatar({"gender": "female"})
    info = render_pair(generate_walker(5, duration_s=1.0, fps=30.0), generate_walker(6, duration_s=1.0, fps=30.0),
                       avatar, tmp_path / "pair.mp4", RenderSettings(width=160, height=96, fps=15.0))
    (tmp_path / "index.html").write_text(PAGE)
    server = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_QuietHandler, directory=str(tmp_path)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield info, f"http://127.0.0.1:{server.server_port}/index.html"
    server.shutdown()
    server.server_close()


@pytest.fixture
def browser():
    with chromium("--mute-audio") as driver:
        yield driver


def test_pair_video_plays_to_its_end_in_chromium(site, browser):
    from selenium.webdriver.support.ui import WebDriverWait

    info, url = site
    duration = probe(info.path)["duration"]
    browser.get(url)
    WebDriverWait(browser, 30 + 3 * duration).until(
        lambda d: "ended" in d.execute_script("return window.events") or "error" in d.execute_script(
            "return window.events"))
    events = browser.execute_script("return window.events")
    assert "error" not in events, browser.execute_script("return document.getElementById('v').error.code")
    assert events[:1] == ["loadedmetadata"] and "playing" in events and events[-1] == "ended"
    width, height, current = browser.execute_script(
        "const v = document.getElementById('v'); return [v.videoWidth, v.videoHeight, v.currentTime]")
    assert (width, height) == (320, 96)
    assert current == pytest.approx(duration, abs=0.15)
