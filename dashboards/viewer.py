"""Rerun viewer processes, bound to the loopback interface only.

rerun 0.41 binds every interface by default: `rr.serve_grpc`, `rr.serve_web_viewer` and `rr.spawn`
(its native viewer's gRPC server) all listen on 0.0.0.0, and the Python API has no bind address for
them. So the bench starts the `rerun` program itself, always with `--bind 127.0.0.1`:

- native viewer: `rerun --bind 127.0.0.1 --port P --expect-data-soon` (needs an X11 or Wayland
  display);
- web viewer:    `rerun --serve-web --bind 127.0.0.1 --port G --web-viewer-port W`
  (the gRPC proxy on G and the viewer's HTTP server on W, both on 127.0.0.1).

Data always reaches the process over its gRPC server (`rerun+http://127.0.0.1:P/proxy`): a live
run's listener, and `bench view` (dashboards.replay.send_rrd). The program is never given a file to
load: rerun 0.41's server then spins one core for as long as it serves (its receiver set polls the
finished file loader), which on a busy 2-core host starved the browser: the first view stayed
empty for ~50 s (docs/dashboard.md, "Time to the first view"). The child runs
with CI=1 in its own environment: rerun's viewer then sends no usage analytics (re_analytics turns
them off on CI); nothing leaves the machine. rerun knows no lifeline, so it runs under the bench's
lifeline guard (bench/lifeline.py), in a session of its own: a killed bench leaves no viewer behind.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

from bench import lifeline
from bench.errors import UserInputError

HOST = "127.0.0.1"
DEFAULT_WEB_PORT = 9090
START_TIMEOUT = 20.0


class ViewerError(UserInputError):
    """A viewer cannot be started here (no display, a port taken, no rerun program)."""


def rerun_program() -> str:
    """The rerun binary shipped in the pinned rerun-sdk wheel (rerun_cli), else `rerun` on PATH."""
    try:
        import rerun_cli
        exe = Path(rerun_cli.__file__).parent / "rerun"
        if exe.is_file():
            return str(exe)
    except ImportError:
        pass
    found = shutil.which("rerun")
    if not found:
        raise ViewerError("no rerun program: install the pinned rerun-sdk (pip install -e .)")
    return found


def child_env() -> dict:
    env = dict(os.environ)
    env["CI"] = "1"                       # no usage analytics from the viewer
    env.pop("FORCE_RERUN_ANALYTICS", None)
    return env


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    try:
        with socket.create_connection((HOST, port), timeout=0.2):
            return True
    except OSError:
        return False


def grpc_url(port: int) -> str:
    return f"rerun+http://{HOST}:{port}/proxy"


class ViewerProcess:
    """A rerun program the bench started; `url` is where a person looks (web) or None (native)."""

    def __init__(self, args: list[str], grpc_port: int, web_port: int | None, what: str,
                 log_path: Path | None = None):
        self.grpc_port, self.web_port, self.what = grpc_port, web_port, what
        self.grpc_url = grpc_url(grpc_port)
        self.url = (f"http://{HOST}:{web_port}/?url={quote(self.grpc_url, safe='')}"
                    if web_port is not None else None)
        self._log = open(log_path, "wb") if log_path else subprocess.DEVNULL
        self.log_path = log_path
        self.proc = lifeline.spawn(args, guard=True, env=child_env(), stdin=subprocess.DEVNULL,
                                   stdout=self._log, stderr=subprocess.STDOUT,
                                   start_new_session=True)
        self._wait_ready()

    def _tail(self) -> str:
        if self.log_path is None or not Path(self.log_path).is_file():
            return ""
        text = Path(self.log_path).read_text(errors="replace").strip().splitlines()
        return ("; rerun said: " + " | ".join(text[-4:])) if text else ""

    def _wait_ready(self) -> None:
        ports = [self.grpc_port] + ([self.web_port] if self.web_port is not None else [])
        deadline = time.monotonic() + START_TIMEOUT
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise ViewerError(f"the {self.what} exited at start (status {self.proc.returncode})"
                                  f"{self._tail()}")
            if all(_listening(p) for p in ports):
                return
            time.sleep(0.05)
        self.stop()
        raise ViewerError(f"the {self.what} did not listen on {HOST}:{ports} within "
                          f"{START_TIMEOUT:g} s{self._tail()}")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait(self) -> int:
        """Until the viewer exits (its window closed) or Ctrl-C; then stop it."""
        try:
            return self.proc.wait()
        except KeyboardInterrupt:
            return 130
        finally:
            self.stop()

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)   # the guard and rerun: its session
                self.proc.wait(timeout=5)
        if self._log is not subprocess.DEVNULL:
            self._log.close()
            self._log = subprocess.DEVNULL


def require_display() -> None:
    if not has_display():
        raise ViewerError("no display for the native viewer (neither DISPLAY nor WAYLAND_DISPLAY "
                          "is set); use --serve for the web viewer on 127.0.0.1")


def start_native(*, port: int | None = None, log_path: Path | None = None) -> ViewerProcess:
    """The native viewer (a window), its gRPC server on 127.0.0.1:port; no file (see above)."""
    require_display()
    port = port or free_port()
    args = [rerun_program(), "--bind", HOST, "--port", str(port), "--expect-data-soon"]
    return ViewerProcess(args, port, None, "native rerun viewer", log_path)


def start_web(*, web_port: int | None = None, grpc_port: int | None = None,
              log_path: Path | None = None) -> ViewerProcess:
    """The web viewer over HTTP on 127.0.0.1:web_port and its gRPC proxy on 127.0.0.1:grpc_port;
    no file (see above)."""
    web_port = DEFAULT_WEB_PORT if web_port is None else web_port
    if web_port == 0:
        web_port = free_port()
    grpc_port = grpc_port or free_port()
    if _listening(web_port):
        raise ViewerError(f"--web-port {web_port}: something already listens on {HOST}:{web_port}")
    args = [rerun_program(), "--serve-web", "--bind", HOST, "--port", str(grpc_port),
            "--web-viewer-port", str(web_port)]
    return ViewerProcess(args, grpc_port, web_port, "rerun web viewer", log_path)


def announce(proc: ViewerProcess, out=None) -> None:
    """Print the web viewer's URL (`web viewer: URL`); nothing for the native viewer."""
    out = out or sys.stdout
    if proc.url:
        print(f"web viewer: {proc.url}", file=out, flush=True)


def optimize_rrd(path: Path, timeout: float = 120.0) -> None:
    """Compact an .rrd's chunks in place (`rerun rrd optimize`, into a temporary file beside it,
    then renamed over it). A failure keeps the original file, which is valid, and says so."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.optimized.rrd")
    try:
        done = subprocess.run([rerun_program(), "rrd", "optimize", str(path), "-o", str(tmp)],
                              env=child_env(), stdin=subprocess.DEVNULL, capture_output=True,
                              timeout=timeout)
        if done.returncode == 0 and tmp.is_file() and tmp.stat().st_size > 0:
            os.replace(tmp, path)
            return
        why = done.stderr.decode(errors="replace").strip().splitlines()[-1:] or ["no output"]
    except (OSError, subprocess.TimeoutExpired) as exc:
        why = [str(exc)]
    tmp.unlink(missing_ok=True)
    print(f"bench: warning: {path}: not compacted ({why[0]}); the file is valid as written",
          file=sys.stderr)
