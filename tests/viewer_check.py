"""Open recordings in the Rerun web viewer in headless Chromium (software GL) and save screenshots.

    python -m tests.viewer_check [--out DIR] [--timeout-s S] RECORDING.rrd ...

For each recording: ``rerun --serve-web`` hosts the web viewer, a local HTTP server the file (the
viewer downloads it whole: much faster than streaming it message by message over gRPC); a
headless Chromium (``--use-angle=swiftshader --enable-unsafe-swiftshader``: WebGL on the CPU) loads
the page at a fixed window size through the DevTools protocol; the script takes a screenshot every
``poll_s`` and waits until the picture has stopped changing (the viewer has loaded the file and
drawn its blueprint) and shows more than a blank canvas; it saves ``<out>/<recording stem>.png``
and prints the time it took. It exits 0 when every recording rendered, 1 otherwise.
``make viewer-check`` runs it on short recordings of each task; ``tests/test_viewer.py`` (marker
``viewer``) on one, and skips when no Chromium is installed.
"""

from __future__ import annotations

import argparse
import base64
import functools
import http.server
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")


@dataclass(frozen=True)
class BrowserCheck:
    """Tunables of the check.

    Attributes
    ----------
    width, height : int
        Browser window, CSS pixels.
    poll_s : float
        Time between screenshots while waiting, s.
    stable_polls : int
        Consecutive equal screenshots that count as "rendered".
    timeout_s : float
        Give up on a recording after this long, s.
    min_std : float
        Pixel standard deviation (0-255) below which a screenshot counts as blank.
    settle_s : float
        Extra wait after the picture is stable, so late panels (tree layout, lanes) are drawn, s.
    """

    width: int = 1400
    height: int = 860
    poll_s: float = 4.0
    stable_polls: int = 5
    timeout_s: float = 600.0
    min_std: float = 12.0
    settle_s: float = 5.0


def find_chromium() -> str | None:
    """The path of an installed Chromium (or Chrome), or None."""
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_http(url: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with urllib.request.urlopen(url, timeout=5) as response:
                response.read(1)
                return
        except OSError:
            if time.monotonic() > deadline:
                raise TimeoutError(f"nothing answered at {url} within {timeout_s:.0f} s")
            time.sleep(0.5)


class _CorsHandler(http.server.SimpleHTTPRequestHandler):
    """Serves files with the CORS header the web viewer (another origin) needs."""

    def end_headers(self) -> None:
        self.send_header("Access-Control-Allow-Origin", "*")
        super().end_headers()

    def log_message(self, *args: object) -> None:  # quiet
        pass


def _serve_file(path: Path) -> tuple[http.server.ThreadingHTTPServer, str]:
    handler = functools.partial(_CorsHandler, directory=str(path.parent))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_address[1]}/{urllib.parse.quote(path.name)}"


class _DevTools:
    """A minimal Chrome DevTools Protocol client over one page's websocket."""

    def __init__(self, ws_url: str) -> None:
        import websocket  # websocket-client: the `viewer` extra; imported here so the suite collects without it

        self._ws = websocket.create_connection(ws_url, timeout=120, suppress_origin=True)
        self._id = 0

    def call(self, method: str, **params: object) -> dict:
        self._id += 1
        self._ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            message = json.loads(self._ws.recv())
            if message.get("id") == self._id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})

    def close(self) -> None:
        self._ws.close()


def _png_pixels(png: bytes) -> np.ndarray:
    from PIL import Image  # pillow comes with matplotlib and imageio (test extras)

    return np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=np.uint8)


def screenshot_recording(recording: Path, out_png: Path, chromium: str, rerun: list[str],
                         check: BrowserCheck = BrowserCheck()) -> float:
    """Serve ``recording`` to the web viewer, load it in headless Chromium, save a screenshot once
    the picture is stable and not blank. Returns the seconds from navigation to a stable picture;
    raises TimeoutError when it never settles."""
    web_port, grpc_port, debug_port = _free_port(), _free_port(), _free_port()
    server = subprocess.Popen([*rerun, "--serve-web", "--web-viewer-port", str(web_port),
                               "--port", str(grpc_port), "--bind", "127.0.0.1"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    files, file_url = _serve_file(Path(recording).resolve())
    profile = tempfile.TemporaryDirectory(prefix="xperience-chromium-")
    browser = None
    try:
        _wait_http(f"http://127.0.0.1:{web_port}/", 60)
        browser = subprocess.Popen(
            [chromium, "--headless=new", "--no-sandbox", "--disable-gpu-sandbox", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", f"--window-size={check.width},{check.height}",
             f"--remote-debugging-port={debug_port}", f"--user-data-dir={profile.name}", "--no-first-run",
             "--hide-scrollbars", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        _wait_http(f"http://127.0.0.1:{debug_port}/json/version", 60)
        with urllib.request.urlopen(f"http://127.0.0.1:{debug_port}/json/list", timeout=10) as response:
            pages = [t for t in json.load(response) if t.get("type") == "page"]
        tools = _DevTools(pages[0]["webSocketDebuggerUrl"])
        try:
            tools.call("Emulation.setDeviceMetricsOverride", width=check.width, height=check.height,
                       deviceScaleFactor=1, mobile=False)
            url = f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(file_url, safe='')}"
            started = time.monotonic()
            tools.call("Page.navigate", url=url)
            last, same = None, 0
            while True:
                time.sleep(check.poll_s)
                png = base64.b64decode(tools.call("Page.captureScreenshot", format="png")["data"])
                pixels = _png_pixels(png)
                if last is not None and pixels.shape == last.shape and np.mean(np.abs(pixels.astype(int) - last)) < 0.5:
                    same += 1
                else:
                    same = 0
                last = pixels
                if same >= check.stable_polls and float(pixels.std()) >= check.min_std:
                    elapsed = time.monotonic() - started - check.stable_polls * check.poll_s
                    time.sleep(check.settle_s)
                    png = base64.b64decode(tools.call("Page.captureScreenshot", format="png")["data"])
                    out_png.parent.mkdir(parents=True, exist_ok=True)
                    out_png.write_bytes(png)
                    return max(elapsed, 0.0)
                if time.monotonic() - started > check.timeout_s:
                    out_png.parent.mkdir(parents=True, exist_ok=True)
                    out_png.with_suffix(".timeout.png").write_bytes(png)
                    raise TimeoutError(f"{recording}: the viewer did not settle within {check.timeout_s:.0f} s")
        finally:
            tools.close()
    finally:
        files.shutdown()
        for process in (browser, server):  # each in its own session: end the whole group (the `rerun`
            if process is not None:        # launcher leaves the viewer binary behind otherwise)
                for sig in (signal.SIGTERM, signal.SIGKILL):
                    try:
                        os.killpg(process.pid, sig)
                        process.wait(timeout=10)
                        break
                    except (ProcessLookupError, subprocess.TimeoutExpired):
                        continue
        profile.cleanup()


def main(argv: list[str] | None = None) -> int:
    from app.telemetry.readback import rerun_cli

    parser = argparse.ArgumentParser(prog="python -m tests.viewer_check", description=__doc__.split("\n\n")[0])
    parser.add_argument("recordings", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path("recordings") / "screenshots")
    parser.add_argument("--timeout-s", type=float, default=BrowserCheck.timeout_s)
    args = parser.parse_args(argv)
    chromium = find_chromium()
    if chromium is None:
        print("no chromium installed (apt-get install chromium)", file=sys.stderr)
        return 1
    check = BrowserCheck(timeout_s=args.timeout_s)
    failed = 0
    for recording in args.recordings:
        out = args.out / f"{recording.stem}.png"
        try:
            seconds = screenshot_recording(recording, out, chromium, rerun_cli(), check)
            print(f"{recording}: rendered in {seconds:.1f} s -> {out}")
        except (TimeoutError, RuntimeError, OSError) as error:
            failed += 1
            print(f"{recording}: {error}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
