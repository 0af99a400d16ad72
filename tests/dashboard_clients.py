"""Headless clients of the dashboard's viewer, for the tests and benchmarks/bench_dashboard.py:

- `Browser`: Debian's Chromium driven by Playwright (`executable_path`: Playwright's own browsers
  are never downloaded); every request off 127.0.0.1 (fonts, analytics, release checks) aborted.
- `StreamSaver`: a rerun client of a viewer's gRPC server that saves what it is sent, in arrival
  order (`rerun --connect URL --save FILE`), bound to 127.0.0.1 like every rerun the bench starts.
- `served_command`: a command that prints `web viewer: URL` (bench view/run --serve), started in
  a session of its own and always ended.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import numpy as np

from dashboards import layout as L
from dashboards import viewer as V

CHROMIUM_NAMES = ("chromium", "chromium-browser")
# software WebGL: the headless machine has no GPU
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
VIEWPORT = {"width": 1600, "height": 1000}
URL_LINE = re.compile(r"web viewer: (http://127\.0\.0\.1:\d+/\S+)")


def chromium_path() -> str | None:
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def grpc_url_of(web_url: str) -> str:
    """The viewer's gRPC proxy URL inside its web URL (`...?url=rerun%2Bhttp...`)."""
    return parse_qs(urlparse(web_url).query)["url"][0]


# -- what a person sees ------------------------------------------------------------------------------
def _rgb(png: bytes) -> np.ndarray:
    from PIL import Image
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _near(img: np.ndarray, colour) -> int:
    return int(np.all(np.abs(img - np.array(colour)) <= 25, axis=-1).sum())


def robot_pixels(png: bytes) -> tuple[float, int]:
    """(grey-level standard deviation of the whole image, pixels of the link colour inside the
    robot panel: the left column's upper half)."""
    img = _rgb(png)
    h, w, _ = img.shape
    return float(img.mean(axis=-1).std()), _near(img[int(0.05 * h):int(0.5 * h), :int(0.3 * w)],
                                                  L.LINK_COLOUR)


def colour_pixels(png: bytes, colour) -> int:
    """Pixels of `colour` anywhere in the screenshot."""
    return _near(_rgb(png), colour)


# -- processes ------------------------------------------------------------------------------------
def command_line(pid: int) -> list[str]:
    """Process `pid`'s arguments ([] if it is gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")[:-1]
    except OSError:
        return []


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process `pid` (0 if it is gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return 0.0
    fields = stat[stat.rindex(")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def descendants(root: int) -> list[int]:
    """Every live process below `root`."""
    children: dict[int, list[int]] = {}
    for name in filter(str.isdigit, os.listdir("/proc")):
        try:
            stat = Path(f"/proc/{name}/stat").read_text()
        except OSError:
            continue
        children.setdefault(int(stat[stat.rindex(")") + 2:].split()[1]), []).append(int(name))
    out, todo = [], [root]
    while todo:
        for child in children.get(todo.pop(), ()):
            out.append(child)
            todo.append(child)
    return out


def rerun_serving(grpc_port: int) -> int | None:
    """The pid of the rerun program serving gRPC on grpc_port (None: none is)."""
    for name in filter(str.isdigit, os.listdir("/proc")):
        args = command_line(int(name))
        if args[:1] == [V.rerun_program()] and "--port" in args[:-1] and \
                args[args.index("--port") + 1] == str(grpc_port):
            return int(name)
    return None


# -- the browser --------------------------------------------------------------------------------------
class Browser:
    """One headless Chromium page on `url`; `outside` lists the requests it aborted."""

    def __init__(self, chromium: str):
        from playwright.sync_api import sync_playwright
        self._pw = sync_playwright().start()
        try:
            self._browser = self._pw.chromium.launch(executable_path=chromium, headless=True,
                                                     args=CHROMIUM_ARGS)
        except BaseException:
            self._pw.stop()
            raise
        self.page = self._browser.new_page(viewport=VIEWPORT)
        self.outside: list[str] = []
        self.page.route("**/*", self._loopback_only)

    def _loopback_only(self, route) -> None:
        url = route.request.url
        if url.startswith(("http://127.0.0.1:", "data:", "blob:")):
            route.continue_()
        else:
            self.outside.append(url)
            route.abort()

    def open(self, url: str) -> None:
        self.page.goto(url)

    def wait_for(self, seen, timeout: float, every: float = 0.5) -> tuple[bytes, float | None]:
        """Screenshots until seen(png) holds or `timeout` s pass: (the last png, the monotonic
        time it was taken when seen held, else None)."""
        deadline = time.monotonic() + timeout
        while True:
            png = self.page.screenshot()
            now = time.monotonic()
            if seen(png):
                return png, now
            if now > deadline:
                return png, None
            time.sleep(every)

    def cpu_seconds(self) -> dict[str, float]:
        """CPU seconds the browser's processes have used so far, by kind: "gpu" (its GPU
        process: here SwiftShader, WebGL in software) and "other" (page, browser, ...). Every
        Chromium process below this one counts: Playwright's driver starts them."""
        out = {"gpu": 0.0, "other": 0.0}
        for pid in descendants(os.getpid()):
            args = " ".join(command_line(pid))
            if "chromium" in args:
                out["gpu" if "--type=gpu-process" in args else "other"] += cpu_seconds(pid)
        return out

    def close(self) -> None:
        try:
            self._browser.close()
        finally:
            self._pw.stop()


# -- a rerun client that saves the stream --------------------------------------------------------------
class StreamSaver:
    """`rerun --connect GRPC_URL --save PATH`, bound to 127.0.0.1; `stop()` ends it with SIGINT so
    the file is complete (rerun finishes it on Ctrl-C)."""

    def __init__(self, grpc_url: str, path: Path, log_path: Path | None = None):
        self.path = Path(path)
        port = V.free_port()
        args = [V.rerun_program(), "--connect", grpc_url, "--save", str(self.path),
                "--bind", V.HOST, "--port", str(port)]
        self.viewer = V.ViewerProcess(args, port, None, "rerun stream saver", log_path)

    def size(self) -> int:
        try:
            return self.path.stat().st_size
        except OSError:
            return 0

    def wait_quiet(self, quiet_s: float = 1.0, timeout: float = 60.0) -> int:
        """Until the saved stream has not grown for `quiet_s` (after it started); its size."""
        deadline = time.monotonic() + timeout
        last, since = -1, time.monotonic()
        while time.monotonic() < deadline:
            size = self.size()
            if size != last:
                last, since = size, time.monotonic()
            elif size > 0 and time.monotonic() - since >= quiet_s:
                break
            time.sleep(0.05)
        return last

    def stop(self) -> None:
        proc = self.viewer.proc
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)    # the guard passes it on to rerun
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        self.viewer.stop()


def store_kinds(rrd: Path) -> list[str]:
    """The store kinds ("Blueprint", "Recording") of an .rrd's messages in file order, one per
    StoreInfo (`rerun rrd print`)."""
    out = subprocess.run([V.rerun_program(), "rrd", "print", str(rrd)], env=V.child_env(),
                         capture_output=True, text=True, timeout=60).stdout
    return re.findall(r"store_id: StoreId\(\s*(\w+),", out)


# -- a command that serves the web viewer --------------------------------------------------------------
class Served:
    """A started command; `url` once it printed `web viewer: URL`; `lines` its output so far,
    each as (monotonic time, text)."""

    def __init__(self, cmd: list[str], **popen):
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True, **popen)
        self.lines: list[tuple[float, str]] = []
        self.url: str | None = None
        self.url_t: float | None = None     # monotonic time the URL was printed
        self._got_url = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append((time.monotonic(), line.rstrip("\n")))
            m = URL_LINE.search(line)
            if m and self.url is None:
                self.url, self.url_t = m.group(1), time.monotonic()
                self._got_url.set()
        self._got_url.set()

    def wait_url(self, timeout: float) -> str:
        if not self._got_url.wait(timeout) or self.url is None:
            raise AssertionError(f"no 'web viewer: URL' within {timeout:g} s: "
                                 f"{[t for _, t in self.lines][-8:]}")
        return self.url

    def wait_line(self, text: str, timeout: float) -> float:
        """The monotonic time of the first output line holding `text`."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for t, line in list(self.lines):
                if text in line:
                    return t
            if self.proc.poll() is not None and not any(text in ln for _, ln in self.lines):
                time.sleep(0.1)    # the reader may still hold the last lines
                if not any(text in ln for _, ln in self.lines):
                    break
            time.sleep(0.05)
        raise AssertionError(f"no line with {text!r} within {timeout:g} s: "
                             f"{[t for _, t in self.lines][-8:]}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)     # Ctrl-C, as a person stops it
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)


@contextmanager
def served_command(cmd: list[str], **popen):
    served = Served(cmd, **popen)
    try:
        yield served
    finally:
        served.stop()


def bench_command(*args: str) -> list[str]:
    """`bench ARGS` with this interpreter."""
    return [sys.executable, "-m", "bench", *args]
