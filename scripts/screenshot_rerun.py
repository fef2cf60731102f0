"""Screenshot a Rerun recording in Rerun's own web viewer, in headless Chromium (docs/visualisation.md).

    python scripts/screenshot_rerun.py RECORDING.rrd OUT.png [--seconds 60] [--size 1600x900]

Starts ``rerun RECORDING.rrd --web-viewer`` bound to 127.0.0.1, opens the viewer in headless Chromium
(software WebGL 2: SwiftShader through ANGLE), waits ``--seconds`` of real time (the wasm viewer compiles
its shaders on the CPU, which takes a while), and saves the page through the DevTools protocol
(``Page.captureScreenshot``). Only loopback addresses are used. Needs the viz3d extra and a
``chromium`` executable (Debian: ``apt-get install chromium``). The DevTools client is the standard
library's (one websocket, text frames only).
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class DevTools:
    """A minimal Chrome DevTools protocol client over one websocket (RFC 6455, unfragmented text frames)."""

    def __init__(self, ws_url: str) -> None:
        url = urllib.parse.urlparse(ws_url)
        self.sock = socket.create_connection((url.hostname, url.port), timeout=120)
        key = base64.b64encode(os.urandom(16)).decode()
        request = (f"GET {url.path} HTTP/1.1\r\nHost: {url.hostname}:{url.port}\r\nUpgrade: websocket\r\n"
                   f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n")
        self.sock.sendall(request.encode())
        response = b""
        while b"\r\n\r\n" not in response:
            response += self.sock.recv(4096)
        if b" 101 " not in response.split(b"\r\n", 1)[0]:
            raise RuntimeError(f"websocket handshake refused: {response[:200]!r}")
        self._buffer = response.split(b"\r\n\r\n", 1)[1]
        self._id = 0

    def _read(self, n: int) -> bytes:
        while len(self._buffer) < n:
            chunk = self.sock.recv(1 << 20)
            if not chunk:
                raise RuntimeError("DevTools connection closed")
            self._buffer += chunk
        out, self._buffer = self._buffer[:n], self._buffer[n:]
        return out

    def _send(self, text: str) -> None:
        payload = text.encode()
        header = bytes([0x81])
        n = len(payload)
        if n < 126:
            header += bytes([0x80 | n])
        elif n < 1 << 16:
            header += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            header += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        self.sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def _receive(self) -> dict:
        message = b""
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            message += self._read(n)
            if b0 & 0x80:  # FIN
                return json.loads(message)

    def call(self, method: str, **params) -> dict:
        self._id += 1
        self._send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            reply = self._receive()
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("recording")
    p.add_argument("out")
    p.add_argument("--seconds", type=float, default=60.0, help="real time to let the viewer load and render")
    p.add_argument("--size", default="1600x900")
    args = p.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("no chromium executable (Debian: apt-get install chromium)", file=sys.stderr)
        return 1
    web_port, grpc_port, debug_port = _free_port(), _free_port(), _free_port()
    viewer = subprocess.Popen([rerun, args.recording, "--web-viewer", "--bind", "127.0.0.1", "--web-viewer-port",
                               str(web_port), "--port", str(grpc_port)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, env=dict(os.environ, BROWSER="true"))
    profile = tempfile.mkdtemp(prefix="rerun-shot-")
    browser = None
    try:
        time.sleep(3.0)
        source = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
        page = f"http://127.0.0.1:{web_port}/?url={source}"
        browser = subprocess.Popen([chromium, "--headless", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
                                    "--enable-unsafe-swiftshader", f"--window-size={width},{height}",
                                    f"--remote-debugging-port={debug_port}", "--remote-debugging-address=127.0.0.1",
                                    f"--user-data-dir={profile}", page],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(60):
            try:
                targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{debug_port}/json", timeout=2))
                target = next(t for t in targets if t.get("type") == "page")
                break
            except (OSError, StopIteration, ValueError):
                time.sleep(1.0)
        else:
            raise RuntimeError("headless chromium did not open its DevTools port")
        tools = DevTools(target["webSocketDebuggerUrl"])
        tools.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
        time.sleep(args.seconds)
        shot = tools.call("Page.captureScreenshot", format="png")
        Path(args.out).write_bytes(base64.b64decode(shot["data"]))
        print(f"wrote {args.out}")
        return 0
    finally:
        for proc in (browser, viewer):
            if proc is not None:
                proc.terminate()
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
        shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
