"""A Rerun recording in Rerun's web viewer, served from this machine (offline), opened in headless
Chromium: the page is loaded, waited for until the scene is drawn, and photographed.

    apt-get install -y --no-install-recommends chromium   # Debian's, once
    .venv/bin/python benchmarks/rerun_web_screenshot.py benchmarks/results/rerun_demos/stack_blocks.rrd \
        --out benchmarks/results/rerun_web/stack_blocks

`rerun --serve-web` hosts the viewer (its web assets ship in the rerun-sdk wheel) and the
recording; Chromium (software rendering) is driven over the DevTools protocol. A screenshot
counts as drawn once more than --min-drawn of its pixels differ from the page's background
(Rerun's loading screen, a logo on a blank page: 0.2%; the drawn viewer: 18%). Writes <out>.png and <out>.json
(time to a drawn page, the drawn fraction).
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import numpy as np
import websocket
from PIL import Image

from gravmad_core.fileio import atomic_write_bytes

VENV_BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_http(url: str, timeout: float) -> bytes:
    deadline = time.monotonic() + timeout
    while True:
        try:
            return urllib.request.urlopen(url, timeout=5).read()
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


class DevTools:
    """One page of a headless Chromium, driven over the DevTools protocol."""

    def __init__(self, port: int, timeout: float) -> None:
        pages = json.loads(wait_http(f"http://127.0.0.1:{port}/json", timeout))
        page = next(p for p in pages if p["type"] == "page")
        self._ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=60)
        self._id = 0

    def call(self, method: str, **params) -> dict:
        self._id += 1
        self._ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            message = json.loads(self._ws.recv())
            if message.get("id") == self._id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message["result"]

    def screenshot(self) -> np.ndarray:
        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    def close(self) -> None:
        self._ws.close()


def drawn_fraction(image: np.ndarray) -> float:
    """The share of pixels unlike the most common colour (the background)."""
    flat = image.reshape(-1, 3)
    colours, counts = np.unique(flat, axis=0, return_counts=True)
    background = colours[counts.argmax()]
    return float(np.mean(np.abs(flat.astype(int) - background).sum(axis=1) > 24))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("recording", type=Path, help="an .rrd file")
    parser.add_argument("--out", type=Path, required=True, help="<out>.png and <out>.json")
    parser.add_argument("--timeout", type=float, default=180.0, help="s to wait for a drawn page")
    parser.add_argument("--min-drawn", type=float, default=0.05, help="share of pixels that must be drawn")
    parser.add_argument("--size", default="1280,800", help="the window, width,height")
    args = parser.parse_args(argv)
    chromium = shutil.which("chromium")
    if chromium is None:
        parser.error("no chromium on PATH (apt-get install -y --no-install-recommends chromium)")
    if not args.recording.is_file():
        parser.error(f"no recording {args.recording}")
    web, grpc, devtools = free_port(), free_port(), free_port()
    # Own process groups, killed whole: .venv/bin/rerun is a wrapper whose child is the server (a
    # kill of the wrapper alone left the server running, a core busy, for the next hour).
    server = subprocess.Popen([str(VENV_BIN / "rerun"), "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc),
                               str(args.recording)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    browser = None
    try:
        wait_http(f"http://127.0.0.1:{web}/", 30.0)
        browser = subprocess.Popen([chromium, "--headless", "--no-sandbox", "--use-angle=swiftshader",
                                    "--enable-unsafe-swiftshader", f"--window-size={args.size}",
                                    f"--remote-debugging-port={devtools}", "--remote-allow-origins=*", "about:blank"],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        page = DevTools(devtools, 30.0)
        source = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/relay", safe="")
        t0 = time.monotonic()
        page.call("Page.navigate", url=f"http://127.0.0.1:{web}/?url={source}")
        while True:
            time.sleep(2.0)
            image = page.screenshot()
            drawn = drawn_fraction(image)
            if drawn >= args.min_drawn or time.monotonic() - t0 > args.timeout:
                break
        time.sleep(3.0)  # the views settle (the 3D view's first frames)
        image, seconds = page.screenshot(), time.monotonic() - t0
        drawn = drawn_fraction(image)
        page.close()
    finally:
        for proc in (browser, server):
            if proc is not None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    png = io.BytesIO()
    Image.fromarray(image).save(png, format="PNG")
    atomic_write_bytes(args.out.with_suffix(".png"), png.getvalue())
    report = {"command": " ".join([".venv/bin/python benchmarks/rerun_web_screenshot.py",
                                   *(argv if argv is not None else sys.argv[1:])]),
              "recording": str(args.recording), "seconds_to_drawn_page": round(seconds, 1),
              "drawn_fraction": round(drawn, 3), "drawn": drawn >= args.min_drawn,
              "chromium": subprocess.run([chromium, "--version"], capture_output=True, text=True).stdout.strip()}
    atomic_write_bytes(args.out.with_suffix(".json"), json.dumps(report, indent=1).encode())
    print(json.dumps(report, indent=1))
    return 0 if report["drawn"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
