"""What a person sees of a page in headless Chromium (Debian's `chromium` and
`chromedriver`, driven by selenium): the checks of the page tests and the screenshots.

    with Browser() as browser:             # raises BrowserUnavailable without chromium
        seen = browser.inspect(Path("renders/paper/report.html"))
        seen.text, seen.videos, seen.images, seen.links, seen.problems()
        seen.overflow          # document width beyond the window's (0: nothing runs off)
        browser.inspect(page, width=400)                  # as a 400 px wide phone shows it
        browser.seek(page, 1.5)   # {"current_time", "video_speed", "cursors": [data-t, ...]}
        browser.screenshot(Path("renders/paper/report.html"), Path("docs/images/report.png"))

A page is opened from its file (file:// URL), so it is checked exactly as it lies in its
folder, offline. `inspect` waits for the document and for every `<video>` to load its
metadata (or fail), then reads each video's duration, each image's naturalWidth, and every
link's target: a `#id` must name an element of the page, any other link a file that exists;
and whether the document is wider than the window (`scrollWidth > innerWidth`: something runs
off the side). `width` emulates a window that wide (Chromium's device metrics), so a 400 px
phone can be checked on any machine. `seek` sets the page's video to a time and reads back
the plots' time cursors (`data-role="time-cursor"`, `data-t` in simulated seconds).
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
# The flags that work on these machines: no sandbox as root, no GPU, no network of its own.
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--mute-audio", "--allow-file-access-from-files")
LOAD_TIMEOUT_S = 30.0

_READ_PAGE = """
const done = arguments[arguments.length - 1];
const videos = Array.from(document.querySelectorAll('video'));
const ready = videos.map(v => new Promise(resolve => {
  if (v.readyState >= 1 || v.error) { resolve(); return; }
  v.addEventListener('loadedmetadata', () => resolve(), {once: true});
  v.addEventListener('error', () => resolve(), {once: true});
  v.load();
}));
const images = Array.from(document.images).map(img => img.decode().catch(() => null));
Promise.all([...ready, ...images]).then(() => done({
  title: document.title,
  text: document.body ? document.body.innerText : '',
  videos: videos.map(v => ({src: v.currentSrc || v.src, duration: v.duration,
                            error: v.error ? v.error.code : null,
                            width: v.videoWidth})),
  images: Array.from(document.images).map(img => ({src: img.currentSrc || img.src,
                                                    complete: img.complete,
                                                    naturalWidth: img.naturalWidth})),
  links: Array.from(document.querySelectorAll('a[href]')).map(a => ({
    href: a.getAttribute('href'), url: a.href,
    target: a.getAttribute('href').startsWith('#')
      ? document.getElementById(a.getAttribute('href').slice(1)) !== null : null})),
  claims: Array.from(document.querySelectorAll('tr.claim')).map(tr => tr.dataset.claim),
  ids: Array.from(document.querySelectorAll('[id]')).map(e => e.id),
  overflow: document.documentElement.scrollWidth - window.innerWidth,
  width: window.innerWidth,
  cursors: Array.from(document.querySelectorAll('[data-role="time-cursor"]'))
    .map(e => parseFloat(e.getAttribute('data-t'))),
  load_ms: (() => { const nav = performance.getEntriesByType('navigation')[0];
                    return nav ? nav.loadEventEnd - nav.startTime : null; })(),
}));
"""

_SEEK = """
const [seconds, done] = [arguments[0], arguments[arguments.length - 1]];
const video = document.querySelector('video');
const speed = JSON.parse(document.getElementById('series-data').textContent).video_speed;
const read = () => done({current_time: video.currentTime, video_speed: speed,
  cursors: Array.from(document.querySelectorAll('[data-role="time-cursor"]'))
    .map(e => parseFloat(e.getAttribute('data-t')))});
const go = () => {
  video.addEventListener('seeked', () => requestAnimationFrame(() => setTimeout(read, 50)),
                         {once: true});
  video.currentTime = seconds;
};
if (video.readyState >= 1) { go(); } else {
  video.addEventListener('loadedmetadata', go, {once: true}); video.load(); }
"""


class BrowserUnavailable(RuntimeError):  # noqa: N818 (unavailable, not an error)
    """No chromium / chromedriver / selenium on this machine."""


@dataclass
class Seen:
    """What the browser showed of one page."""

    path: Path
    title: str
    text: str
    videos: list[dict[str, Any]]
    images: list[dict[str, Any]]
    links: list[dict[str, Any]]
    claims: list[str]
    ids: list[str] = field(default_factory=list)
    overflow: int = 0
    width: int = 0
    cursors: list[float] = field(default_factory=list)
    load_ms: float | None = None

    def broken_links(self) -> list[str]:
        """Links that lead nowhere: a missing `#id`, or a file that does not exist."""
        broken = []
        for link in self.links:
            if link["href"].startswith("#"):
                if not link["target"]:
                    broken.append(link["href"])
                continue
            url = urlparse(link["url"])
            if url.scheme != "file" or not Path(unquote(url.path)).is_file():
                broken.append(link["href"])
        return broken

    def problems(self) -> list[str]:
        """Everything a person would see as broken: a blank page, a video that does not
        play (no duration), an image that did not load, a link to nothing."""
        found = []
        if len(self.text.strip()) < 20:
            found.append("the page is blank")
        for video in self.videos:
            duration = video["duration"]
            if video["error"] is not None or not duration or duration != duration \
                    or duration <= 0:
                found.append(f"video {video['src']} does not play (duration {duration}, "
                             f"error {video['error']})")
        for image in self.images:
            if not image["complete"] or image["naturalWidth"] <= 0:
                found.append(f"image {image['src']} did not load")
        found += [f"link {href} leads nowhere" for href in self.broken_links()]
        if self.overflow > 0:
            found.append(f"the page is {self.overflow} px wider than the {self.width} px window")
        return found


class Browser:
    """One headless Chromium for several pages (a fresh profile folder, removed on close)."""

    def __init__(self, width: int = 1200, height: int = 900) -> None:
        self.size = (width, height)
        self._profile: str | None = None
        self._driver: Any = None

    def __enter__(self) -> Browser:
        try:
            from selenium import webdriver
            from selenium.webdriver.chrome.service import Service
        except ImportError as err:
            raise BrowserUnavailable(f"selenium is not installed ({err})") from None
        for program in (CHROMIUM, CHROMEDRIVER):
            if not Path(program).exists():
                raise BrowserUnavailable(f"{program} not found (apt-get install chromium "
                                         "chromium-driver)")
        self._profile = tempfile.mkdtemp(prefix="lbcs-chromium-")
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for flag in (*FLAGS, f"--user-data-dir={self._profile}",
                     f"--window-size={self.size[0]},{self.size[1]}"):
            options.add_argument(flag)
        self._driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER),
                                        options=options)
        self._driver.set_script_timeout(LOAD_TIMEOUT_S)
        self._driver.set_page_load_timeout(LOAD_TIMEOUT_S)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._driver is not None:
            self._driver.quit()
        if self._profile:
            shutil.rmtree(self._profile, ignore_errors=True)

    def open(self, path: Path) -> None:
        self._driver.get(path.resolve().as_uri())

    def inspect(self, path: Path, width: int | None = None, media: str = "") -> Seen:
        """Open the page (in a window `width` px wide, default the browser's; `media`
        "print" lays it out as printed) and read what it shows (module docstring)."""
        self._emulate(width, self.size[1])
        self._driver.execute_cdp_cmd("Emulation.setEmulatedMedia", {"media": media})
        try:
            self.open(path)
            seen = self._driver.execute_async_script(_READ_PAGE)
        finally:
            self._driver.execute_cdp_cmd("Emulation.setEmulatedMedia", {"media": ""})
        return Seen(path=path, **seen)

    def evaluate(self, path: Path, script: str, *args: Any) -> Any:
        """Open the page, wait until it has loaded, run `script` (a function body that may
        read `arguments`) and return what it returns."""
        self._emulate(None, self.size[1])
        self.open(path)
        self._driver.execute_async_script(_READ_PAGE)
        return self._driver.execute_script(script, *args)

    def seek(self, path: Path, seconds: float) -> dict[str, Any]:
        """Open the page, set its video to `seconds` and read the time cursors once the video
        has sought: {"current_time", "video_speed", "cursors"}."""
        self._emulate(None, self.size[1])
        self.open(path)
        return self._driver.execute_async_script(_SEEK, seconds)

    def print_pdf(self, path: Path) -> bytes:
        """The page printed to PDF (A4) as Chromium prints it."""
        import base64

        self._emulate(None, self.size[1])
        self.open(path)
        self._driver.execute_async_script(_READ_PAGE)
        printed = self._driver.execute_cdp_cmd("Page.printToPDF", {"paperWidth": 8.27,
                                                                  "paperHeight": 11.69})
        return base64.b64decode(printed["data"])

    def screenshot(self, path: Path, png: Path, height: int | None = None,
                   width: int | None = None, anchor: str | None = None,
                   seek_s: float | None = None) -> None:
        """A PNG of the page's top `height` pixels (default: the whole page, up to 4000) in a
        window `width` px wide (default the browser's); with `anchor`, of the window scrolled
        to the element of that id; with `seek_s`, the page's video set to that time first."""
        self.inspect(path, width)  # every image and video loaded
        if seek_s is not None:
            self._driver.execute_async_script(_SEEK, seek_s)
        full = self._driver.execute_script("return document.documentElement.scrollHeight")
        self._emulate(width, min(height or full, 4000))
        if anchor:
            self._driver.execute_script(
                "document.getElementById(arguments[0]).scrollIntoView()", anchor)
        png.parent.mkdir(parents=True, exist_ok=True)
        self._driver.save_screenshot(str(png))
        self._emulate(None, self.size[1])

    def _emulate(self, width: int | None, height: int) -> None:
        """Show pages in a window `width` x `height` (None: the browser's own width)."""
        self._driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", {
            "width": width or self.size[0], "height": height, "deviceScaleFactor": 1,
            "mobile": False})
