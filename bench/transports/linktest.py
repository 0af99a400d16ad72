"""The link check behind `bench link test`: numbered sensor frames to an echo peer and back.

``run_link_test(transport, n)`` needs only an open transport whose far end echoes (a board with
an echo firmware, or bench.transports.echo); ``EchoPeer`` starts such a peer over a medium it sets
up itself (a linked pty pair for serial and slcan, a loopback Zenoh endpoint, a thread for the
in-process transports). Result keys are documented in docs/transports.md.
"""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Callable, Optional

import numpy as np

from bench import lifeline
from bench.transports import (Transport, TransportIOError, TransportOptions,
                              TransportTimeoutError, open_transport, parse_options)
from bench.transports.endpoints import free_tcp_port
from bench.transports.options import option_argv
from protocols import codec, frames
from protocols.errors import FrameError

__all__ = ["EchoPeer", "EchoProcess", "LinkBroken", "LinkBrokenWith", "RESULT_KEYS",
           "echo_command", "free_tcp_port", "run_link_test", "sensor_frame"]

PROBE_SEQ0 = 0xFFFF0000  # probes are numbered far above the test frames, so never mistaken
RESULT_KEYS = ("transport", "peer", "frames", "rate_hz", "frame_bytes", "sent", "received",
               "lost", "in_flight", "dropped", "reordered", "duplicated", "corrupt",
               "corrupt_undetected", "other_frames", "loss_ratio", "rtt_min_ms",
               "rtt_p50_ms", "rtt_p99_ms", "rtt_max_ms", "rtt_mean_ms", "duration_s",
               "frames_per_s", "bench_cpu_s", "faults", "max_loss", "ok", "error", "transport_stats")


class LinkBroken(TransportTimeoutError):
    """The peer never answered, or stopped answering altogether."""


_SENSOR_RANGES: list[tuple[str, int, int]] = []


def sensor_frame(seq: int, rng: random.Random) -> list[tuple[int, bytes]]:
    """A real encoded sensor frame: random in-range register values, sequence number ``seq``."""
    if not _SENSOR_RANGES:
        _SENSOR_RANGES.extend((name, int(lo), int(hi)) for name in codec.signals("sensors")
                              for lo, hi in [codec.signal_range("sensors", name)])
    values = {name: rng.randint(lo, hi) for name, lo, hi in _SENSOR_RANGES}
    values["seq"] = seq
    values["bench_time_us"] = (seq * 1000) & 0xFFFFFFFF
    return codec.encode("sensors", values)


def _key(msgs) -> tuple:
    return tuple((cid, bytes(data)) for cid, data in msgs)


def _damage_count(stats: dict) -> int:
    """Frames the transport itself saw arrive damaged (before any content check)."""
    n = stats.get("frames_rejected", 0)
    n += sum(stats.get("decoder_errors", {}).values())
    n += stats.get("assembler_errors", {}).get("incomplete", 0)
    return n


def _dropped(stats: dict) -> int:
    """Frames an injected fault dropped (either direction), 0 without a fault wrapper."""
    return stats.get("faults", {}).get("dropped_messages", 0)


def run_link_test(t: Transport, n: int, rate_hz: Optional[float] = None, seed: int = 0,
                  connect_timeout: float = 10.0, drain_timeout: float = 1.0,
                  progress: Optional[Callable[[str], None]] = None,
                  rtt_sink: Optional[list] = None,
                  peer_gone: Optional[Callable[[], Optional[str]]] = None) -> dict:
    """Send ``n`` sensor frames over ``t`` to an echo peer; count what comes back.

    Raises LinkBroken if no probe is answered within ``connect_timeout`` s. Frames are sent as
    fast as the link takes them, or paced at ``rate_hz``; the run ends when all are back or
    none has arrived for ``drain_timeout`` s after the last was sent. It ends early, raising
    LinkBrokenWith (the counts so far in ``result``), when ``peer_gone()`` (None while the peer
    lives, else why it is gone) says the peer died, or when a send has blocked for
    ``connect_timeout`` s with nothing received meanwhile (a peer that stopped reading).
    ``rtt_sink``, if given, receives every round-trip time (ms) in send order.
    """
    gone = peer_gone or (lambda: None)
    say = progress or (lambda msg: None)
    rng = random.Random(seed)
    test_frames = [sensor_frame(i, rng) for i in range(n)]
    index = {_key(m): i for i, m in enumerate(test_frames)}
    frame_bytes = len(frames.pack(test_frames[0])) if n else 0

    # -- handshake: probe until the peer answers -------------------------------------------------
    say(f"waiting up to {connect_timeout:g} s for the echo peer")
    probes = set()
    t_end = time.monotonic() + connect_timeout
    answered = False
    k = 0
    while time.monotonic() < t_end and not answered:
        if why := gone():
            raise LinkBroken(f"{why} before it answered ({k} probe frames sent over {t.name})")
        probe = sensor_frame(PROBE_SEQ0 + k, rng)
        probes.add(_key(probe))
        k += 1
        t.send("sensors", probe)
        t_probe = time.monotonic() + 0.1
        while time.monotonic() < min(t_probe, t_end):
            got = t.recv(max(0.0, min(t_probe, t_end) - time.monotonic()))
            if got is not None and _key(got[1]) in probes:
                answered = True
                break
    if not answered:
        why = gone()
        raise LinkBroken(f"no answer from the echo peer within {connect_timeout:g} s "
                         f"({k} probe frames sent over {t.name})" + (f"; {why}" if why else ""))
    while t.recv(0.05) is not None:  # late answers to earlier probes
        pass

    # -- the test --------------------------------------------------------------------------------
    base = t.stats
    base_dropped = _dropped(base)
    sent_at = np.full(n, np.nan)
    rtt = np.full(n, np.nan)
    sent = [0]
    sending = [None]   # when the send under way began (None between sends): a stall shows here
    send_error: list[BaseException] = []
    stop = threading.Event()

    def sender() -> None:
        t0 = time.monotonic()
        try:
            for i, msgs in enumerate(test_frames):
                if rate_hz:
                    delay = t0 + i / rate_hz - time.monotonic()
                    if delay > 0:
                        stop.wait(delay)
                if stop.is_set():
                    return
                sent_at[i] = sending[0] = time.monotonic()
                t.send("sensors", msgs)
                sending[0] = None
                sent[0] = i + 1
        except Exception as exc:  # reported by the main thread
            send_error.append(exc)

    received = reordered = duplicated = mismatched = other = 0
    highest = -1
    broken = None   # why the test ended before its drain: the peer died, the link stalled
    th = threading.Thread(target=sender, name="link-test-sender", daemon=True)
    cpu_start = time.process_time()
    t_start = time.monotonic()
    th.start()
    last_rx = time.monotonic()
    next_report = t_start + 1.0
    try:   # however it ends (KeyboardInterrupt too), the sender stops
        while True:
            got = t.recv(0.05)
            now = time.monotonic()
            if got is not None:
                last_rx = now
                i = index.get(_key(got[1]))
                if got[0] != "sensors":
                    other += 1  # a board may send heartbeats or telemetry besides its echoes
                elif i is None:
                    if _key(got[1]) not in probes:
                        mismatched += 1
                elif not np.isnan(rtt[i]):
                    duplicated += 1
                else:
                    # from the send to when the frame arrived, not to when this loop got to it
                    rtt[i] = getattr(got, "t_recv", now) - sent_at[i]
                    received += 1
                    if i < highest:
                        reordered += 1
                    highest = max(highest, i)
            if now >= next_report:
                say(f"{sent[0]}/{n} sent, {received} back")
                next_report = now + 1.0
            if received == n or send_error:
                break
            if why := gone():
                broken = f"{why} after {sent[0]} of {n} frames were sent and {received} came back"
                break
            began = sending[0]
            if began is not None and now - max(began, last_rx) > connect_timeout:
                broken = (f"the link stalled: a send has blocked for {now - began:.1f} s with "
                          f"nothing received (the peer stopped reading?) after {sent[0]} of {n} "
                          "frames")
                break
            if got is None and not th.is_alive():
                if now - max(last_rx, sent_at[n - 1] if n else t_start) > drain_timeout:
                    break
                # every frame either back or dropped by an injected fault (exactly one frame each)?
                dropped = _dropped(t.stats) - base_dropped
                if dropped and received + dropped >= sent[0]:
                    break
    finally:
        stop.set()
    th.join(timeout=5 if broken is None else 0.5)   # a stalled sender is freed by close()
    duration = time.monotonic() - t_start
    cpu = time.process_time() - cpu_start
    if send_error and broken is None:
        raise TransportIOError(f"sending failed after {sent[0]} frames: {send_error[0]}")
    stats = t.stats
    corrupt = mismatched + _damage_count(stats) - _damage_count(base)
    dropped = _dropped(stats) - base_dropped
    # every frame sent is back, lost or in flight. A drained test waited for each frame long
    # enough, so what is missing is lost; one that ended early knows only the injected drops
    # are lost, and the rest were still on their way
    missing = sent[0] - received
    in_flight = 0 if broken is None else max(0, missing - dropped)
    rtts = rtt[~np.isnan(rtt)] * 1e3
    if rtt_sink is not None:
        rtt_sink.extend(rtts.tolist())

    def ms(x) -> Optional[float]:
        return round(float(x), 4) if rtts.size else None

    result = {
        "transport": t.name, "frames": n, "rate_hz": rate_hz, "frame_bytes": frame_bytes,
        "sent": sent[0], "received": received, "lost": missing - in_flight,
        "in_flight": in_flight, "dropped": dropped if "faults" in stats else None,
        "reordered": reordered, "duplicated": duplicated, "corrupt": corrupt,
        "corrupt_undetected": mismatched, "other_frames": other,
        "loss_ratio": round((missing - in_flight) / sent[0], 6) if sent[0] else None,
        "rtt_min_ms": ms(rtts.min()) if rtts.size else None,
        "rtt_p50_ms": ms(np.percentile(rtts, 50)) if rtts.size else None,
        "rtt_p99_ms": ms(np.percentile(rtts, 99)) if rtts.size else None,
        "rtt_max_ms": ms(rtts.max()) if rtts.size else None,
        "rtt_mean_ms": ms(rtts.mean()) if rtts.size else None,
        "duration_s": round(duration, 4),
        "frames_per_s": round(received / duration, 1) if duration > 0 else None,
        "bench_cpu_s": round(cpu, 4),
        "transport_stats": stats,
    }
    say(f"{result['sent']} sent, {received} back, {result['lost']} lost, {in_flight} in flight, "
        f"{reordered} reordered, {corrupt} corrupt, rtt p50 {result['rtt_p50_ms']} ms "
        f"p99 {result['rtt_p99_ms']} ms")
    if broken is not None:
        raise LinkBrokenWith(result, broken)
    if n and received == 0:
        raise LinkBrokenWith(result)
    return result


class LinkBrokenWith(LinkBroken):
    """Probes were answered, then the test broke off (``why``) or no test frame came back;
    ``result`` holds the counts."""

    def __init__(self, result: dict, why: Optional[str] = None) -> None:
        super().__init__(why or f"the echo peer answered the probes, then none of "
                                f"{result['sent']} frames came back")
        self.result = result


# -- peers ---------------------------------------------------------------------------------------
def _options(transport: str, options) -> TransportOptions:
    """An options object from one, or from a dict of keyword options."""
    if isinstance(options, TransportOptions):
        return options
    return parse_options(transport, options or {}, transport)


def echo_command(transport: str, options, bare: bool = False) -> list[str]:
    """The command line of a bench.transports.echo process for firmware-side ``options``."""
    cmd = [sys.executable, "-m", "bench.transports.echo",
           *option_argv(_options(transport, options))]
    return cmd + (["--bare"] if bare else [])


class EchoProcess:
    """A bench.transports.echo child process on the bench's lifeline (it exits when we do,
    however); its stderr is kept for error messages."""

    def __init__(self, cmd: list[str]) -> None:
        self.cmd = cmd
        self._err = tempfile.TemporaryFile()
        # the child imports bench and protocols from where this process did, installed or not
        self.proc = lifeline.spawn(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                   stderr=self._err, env=lifeline.python_env())

    def stderr(self) -> str:
        self._err.seek(0)
        return self._err.read().decode(errors="replace").strip()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def gone(self) -> Optional[str]:
        """None while the peer runs, else how it ended (and its last word on stderr)."""
        rc = self.proc.poll()
        if rc is None:
            return None
        if rc < 0:
            try:
                how = f"died ({signal.Signals(-rc).name})"
            except ValueError:
                how = f"died (signal {-rc})"
        else:
            how = f"exited with code {rc}"
        err = self.stderr().splitlines() if rc > 0 and not self._err.closed else []
        return f"the echo peer {how}" + (f": {err[-1]}" if err else "")

    def stop(self, kill: bool = False) -> None:
        if self.proc.poll() is None:
            if kill:
                self.proc.kill()
            else:
                self.proc.terminate()
                self.proc.send_signal(signal.SIGCONT)   # a frozen peer acts on the SIGTERM too
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._err.close()


class _EchoThread:
    """An echo peer inside this process (inproc, and python-can's in-process virtual bus)."""

    def __init__(self, options: TransportOptions) -> None:
        self._stop = threading.Event()
        self._t = open_transport(options.transport, role="firmware", options=options)
        self.unsendable = 0  # frames that unpacked but could not be sent back (never expected)
        self._th = threading.Thread(target=self._run, daemon=True, name="echo")
        self._th.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            frame = self._t.recv(0.05)
            if frame is not None:
                try:
                    self._t.send(frame.kind, frame.msgs)
                except FrameError:  # a damaged frame must not end the peer: count it, go on
                    self.unsendable += 1

    def alive(self) -> bool:
        return self._th.is_alive()

    def gone(self) -> Optional[str]:
        return None if self._th.is_alive() else "the echo thread ended"

    def stderr(self) -> str:
        return ""

    def stop(self, kill: bool = False) -> None:
        self._stop.set()
        self._th.join(timeout=2)
        self._t.close()


class EchoPeer:
    """Sets up a loopback medium (the transport's own ``loopback()``) and an echo peer on its far
    end; ``bench_options`` (keywords) / ``bench`` (options object) open our end.
    """

    def __init__(self, transport: str, options=None, bare: bool = False) -> None:
        self.transport = transport
        self.peer = None
        self.loop = _options(transport, options).loopback()
        self.pty = self.loop.pty
        self.bench = self.loop.bench
        self.bench_options = self.bench.kwargs()
        self.peer_options = self.loop.peer.kwargs()
        self.bare = bare
        try:
            self.start()
        except BaseException:
            self.close()
            raise

    def start(self) -> None:
        if self.loop.in_process:
            self.peer = _EchoThread(self.loop.peer)
        else:
            self.peer = EchoProcess(echo_command(self.transport, self.loop.peer, self.bare))

    def stop_peer(self, kill: bool = False) -> None:
        if self.peer is not None:
            self.peer.stop(kill=kill)

    def gone(self) -> Optional[str]:
        """None while the echo peer runs, else why it does not (run_link_test's peer_gone)."""
        return None if self.peer is None else self.peer.gone()

    def close(self) -> None:
        self.stop_peer()
        if self.pty is not None:
            self.pty.close()

    def __enter__(self) -> "EchoPeer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
