"""RerunListener: the loop listener (start/frame/row/event/end, bench/loop/engine.py) that logs a
run to a rerun RecordingStream as it happens, and saves it as DIR/run.rrd.

    lst = RerunListener("runs/x", serve=True)        # or spawn=True, or a RecordingStream
    run_scenario(scn, "sil", Path("runs/x"), listeners=[lst])
    lst.verdict(verdict.to_json()); lst.close()

Rows are buffered per group and sent as columns (`send_columns`, one call per series per batch)
every `batch_s` of bench time or `batch_wall_s` of wall time, whichever comes first: a 1 kHz plant
costs the same number of rerun calls per second as a 100 Hz one. The robot's drawing is one row
per plant frame inside those columns, so scrubbing the timeline shows every frame.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from bench import drawing as G
from dashboards import layout as L
from dashboards import viewer as V
from dashboards.verdict_panel import verdict_markdown

from bench.loop.plant_events import event_line
from bench.loop.schema import RRD_FILE  # noqa: E402,F401 (re-exported: dashboards.RRD_FILE)
BATCH_S = 1.0          # bench seconds per batch of columns (a flush costs ~7 ms, whatever its size)
BATCH_WALL_S = 0.2     # wall seconds: a slow (real-time) run still shows within this
HOLD_NAMES = {0: "open", 1: "closed (off the line)", 2: "holding the line"}


def bench_ns(t) -> np.ndarray:
    """Bench seconds as the timeline's integer nanoseconds, rounded (rerun would truncate
    2.05 s to 2.049999999 s)."""
    return np.round(np.asarray(t, dtype=np.float64) * 1e9).astype("timedelta64[ns]")


def _rrd_path(target) -> Path:
    p = Path(target)
    return p if p.suffix == ".rrd" else p / RRD_FILE


def plant_events(lines) -> list[tuple[float, str]]:
    """The plant's own event lines (verdict.json's plant_events) as (bench time, text)
    (bench.loop.plant_events.event_line); lines without a time are left out."""
    return [e for e in map(event_line, map(str, lines)) if e is not None]


class RerunListener:
    """Loop listener logging to rerun. `target`: a RecordingStream (used as is: its sinks are the
    caller's) or a path (a run folder, whose run.rrd is written, or a .rrd file)."""

    name = "dashboard"

    def __init__(self, target, *, spawn: bool = False, serve: bool = False,
                 web_port: int | None = None, parameters: Mapping | None = None, scales=None,
                 title: str | None = None, batch_s: float = BATCH_S,
                 batch_wall_s: float = BATCH_WALL_S, close_on_end: bool = False,
                 viewer_log: Path | None = None, optimize: bool = True, limits=(),
                 viewer: V.ViewerProcess | None = None,
                 on_viewer: Callable[[V.ViewerProcess], None] | None = None):
        if spawn + serve + (viewer is not None) > 1:
            raise V.ViewerError("choose one of the native viewer (spawn), the web viewer (serve) "
                                "and a running viewer (viewer)")
        to_path = isinstance(target, (str, os.PathLike))
        if (spawn or serve or viewer is not None) and not to_path:
            raise V.ViewerError("a viewer needs a path: a given RecordingStream keeps its own sinks")
        self.params = G.plant_parameters(parameters)
        self._scales = scales
        self.batch_s, self.batch_wall_s = batch_s, batch_wall_s
        self.close_on_end = close_on_end
        self.optimize = optimize
        self.limits = tuple(limits)     # layout.LimitLine: the scenario's limits, as levels
        self.viewer: V.ViewerProcess | None = viewer
        self.path: Path | None = None
        if to_path:
            self.path = _rrd_path(target)
            self.path.parent.mkdir(parents=True, exist_ok=True)
        # The viewer first, announced at once (on_viewer): no display or a taken port fails before
        # the run, and a browser loads the web viewer while rerun is imported and the blueprint
        # built (3 s of a busy host's time before the first data could be sent).
        if spawn:
            self.viewer = V.start_native(log_path=viewer_log)
        elif serve:
            self.viewer = V.start_web(web_port=web_port, log_path=viewer_log)
        try:
            if on_viewer is not None and (spawn or serve):
                on_viewer(self.viewer)
            import rerun as rr
            self._rr = rr
            self._blueprint = L.blueprint(self.params)
            if self.path is None:
                self.rec = target
            else:
                self.rec = rr.RecordingStream(L.APP_ID)
                sinks = [rr.FileSink(str(self.path))]
                if self.viewer is not None:
                    sinks.append(rr.GrpcSink(self.viewer.grpc_url))
                # the blueprint goes first on every sink: the viewer lays out its panels before
                # the data arrives
                self.rec.set_sinks(*sinks, default_blueprint=self._blueprint)
        except BaseException:
            if spawn or serve:
                self.stop_viewer()
            raise
        if title:
            self.rec.send_recording_name(title)
        self._buf: dict[str, tuple[list, list]] = {}
        self._names: dict[str, tuple[str, ...]] = {}
        self._series = {}
        for s in L.SERIES:
            self._series.setdefault(s.group, []).append(s)
        self._truth: dict[str, tuple[np.ndarray, np.ndarray]] = {}   # plant NAME -> (t, value)
        self._fsm_names: dict[int, str] = {}
        self._fsm_last = None
        self._hold_last = {L.HOLD_A: None, L.HOLD_B: None}
        self._last_t = -np.inf
        self._last_wall = time.monotonic()
        self._closed = False
        self.frames = 0

    # -- listener interface -------------------------------------------------------------------------
    def start(self, groups: dict, units: dict, choices: dict) -> None:
        rr = self._rr
        self._names = {g: tuple(n) for g, n in groups.items()}
        self._buf = {g: ([], []) for g in self._names}
        self._fsm_names = {int(k): v for k, v in choices.get("telemetry.fsm_state", {}).items()}
        scene = G.static_scene(self.params)
        self.rec.log(L.LINE, rr.LineStrips2D([scene["line"]], colors=[L.LINE_COLOUR], radii=0.006,
                                             labels=["line"]), static=True)
        if "damper" in scene:
            self.rec.log(L.DAMPER, rr.LineStrips2D([scene["damper"]], colors=[L.DAMPER_COLOUR],
                                                   radii=0.006, labels=["damper"]), static=True)
        for s in L.SERIES:
            self.rec.log(s.path, rr.SeriesLines(names=[s.label], colors=[s.colour], widths=[1.5]),
                         static=True)
        for line in self.limits:
            self.rec.log(line.path, rr.SeriesLines(names=[line.label], colors=[L.LIMIT],
                                                   widths=[1.0]), static=True)
            self._send(line.path, np.array([line.t0, line.t1]), np.array([line.value] * 2))
        self.rec.log(L.VERDICT, rr.TextDocument("*The run is in progress: the verdict comes at its end.*",
                                                media_type=rr.MediaType.MARKDOWN), static=True)

    def frame(self, t_bench: float, direction: str, kind: str, payload: bytes) -> None:
        pass   # the wire's bytes are the recorder's; the dashboard shows what they carried

    def row(self, group: str, t_bench: float, row) -> None:
        buf = self._buf.get(group)
        if buf is None:
            return
        buf[0].append(t_bench)
        buf[1].append(np.array(row, dtype=np.float64))
        if group == "plant":
            self.frames += 1
            now = time.monotonic()
            if t_bench - self._last_t >= self.batch_s or now - self._last_wall >= self.batch_wall_s:
                self.flush()
                self._last_t, self._last_wall = t_bench, now

    def event(self, t_bench: float, kind: str, info: dict) -> None:
        detail = ", ".join(f"{k}={v}" for k, v in info.items())
        level = "ERROR" if kind in ("run_failed",) or kind.startswith("collided") else "INFO"
        self.rec.set_time(L.TIMELINE, duration=bench_ns(t_bench)[()])
        self.rec.log(L.EVENTS, self._rr.TextLog(f"{kind}{': ' + detail if detail else ''}", level=level))

    def end(self, result) -> None:
        self.flush()
        reason = getattr(result, "reason", "") or "ran to its end"
        self.event(float(getattr(result, "bench_s", self._last_t)), "run_end", {"reason": reason})
        if self.close_on_end:
            self.close()

    # -- after the run ------------------------------------------------------------------------------
    def verdict(self, verdict: dict) -> None:
        """Show the verdict's measurements (verdict.json's content) in the Verdict panel."""
        self.rec.log(L.VERDICT, self._rr.TextDocument(verdict_markdown(verdict),
                                                      media_type=self._rr.MediaType.MARKDOWN),
                     static=True)
        for t, text in plant_events(verdict.get("plant_events") or ()):
            self.rec.set_time(L.TIMELINE, duration=bench_ns(t)[()])
            level = "ERROR" if text.startswith(("collision", "miss")) else "INFO"
            self.rec.log(L.EVENTS, self._rr.TextLog(f"plant: {text}", level=level))

    def close(self) -> None:
        """Flush and finish the .rrd (its footer), then compact it (`rerun rrd optimize`: the
        live batches are many small chunks, slow to load). A viewer we started keeps running: a
        person is looking at it (see `stop_viewer`)."""
        if self._closed:
            return
        self._closed = True
        self.flush()
        self.rec.flush()
        if self.path is not None:
            self.rec.disconnect()
            if self.optimize:
                V.optimize_rrd(self.path)

    def stop_viewer(self) -> None:
        if self.viewer is not None:
            self.viewer.stop()

    # -- columns ------------------------------------------------------------------------------------
    def flush(self) -> None:
        """Send every buffered row as columns."""
        blocks = {}
        for g, (ts, rows) in self._buf.items():
            if ts:
                blocks[g] = (np.asarray(ts, dtype=np.float64),
                             dict(zip(self._names[g], np.asarray(rows, dtype=np.float64).T)))
                ts.clear()
                rows.clear()
        if blocks:
            self.log_blocks(blocks)

    def log_blocks(self, blocks: dict) -> None:
        """blocks: group -> (t array, {signal: array}); the plant's and the sensors' of the same
        frames together (the IR beam needs both)."""
        for g, (t, cols) in blocks.items():
            self._scalars(g, t, cols)
        if "plant" in blocks:
            t, cols = blocks["plant"]
            self._keep_truth(t, cols)
            self._derived(t, cols)
            self._robot(t, cols, blocks.get("sensors"))
            self._holds(t, cols)
        if "telemetry" in blocks:
            self._fsm(*blocks["telemetry"])
            self._errors(*blocks["telemetry"])

    def _send(self, path: str, t: np.ndarray, values: np.ndarray) -> None:
        rr = self._rr
        self.rec.send_columns(path, indexes=[rr.TimeColumn(L.TIMELINE, duration=bench_ns(t))],
                              columns=rr.Scalars.columns(scalars=values))

    def _scalars(self, group: str, t: np.ndarray, cols: dict) -> None:
        for s in self._series.get(group, ()):
            if s.signal in cols:
                self._send(s.path, t, cols[s.signal] * s.scale)

    def _derived(self, t: np.ndarray, cols: dict) -> None:
        p = self.params
        one = np.ones_like(t)
        values = {"duty_high": one, "duty_low": -one,
                  "capacity_high": one * p["F_hold_max"], "capacity_low": -one * p["F_hold_max"]}
        if "I_limit" in cols:
            i_lim = cols["I_limit"]
            tau = p["eta_gear"] * p["N_gear"] * p["k_m"] * i_lim   # tau = eta N k_m I (plant_fmu.md)
            values.update(current_high=i_lim, current_low=-i_lim, torque_high=tau, torque_low=-tau)
        for s in self._series.get("derived", ()):
            if s.signal in values:
                self._send(s.path, t, values[s.signal])

    def _keep_truth(self, t: np.ndarray, cols: dict) -> None:
        """The plant's values the errors need: this block's, after the last frame of the block
        before (a frame's telemetry can come in the block after its plant row)."""
        for s in self._series.get("error", ()):
            if s.signal in cols:
                old_t, old_v = self._truth.get(s.signal, (np.empty(0), np.empty(0)))
                self._truth[s.signal] = (np.concatenate([old_t[-1:], t]),
                                         np.concatenate([old_v[-1:], cols[s.signal]]))

    def _errors(self, t: np.ndarray, cols: dict) -> None:
        """est_NAME - NAME at the telemetry's frames (the same bench times as the plant's)."""
        for s in self._series.get("error", ()):
            est, truth = cols.get(f"est_{s.signal}"), self._truth.get(s.signal)
            if est is None or truth is None or not len(truth[0]):
                continue
            keep = t <= truth[0][-1]               # frames whose truth has arrived
            if keep.any():
                tt = t[keep]
                self._send(s.path, tt, (est[keep] - np.interp(tt, *truth)) * s.scale)

    def _transmission(self, counts: np.ndarray) -> np.ndarray:
        """IR beam transmission 0 (blocked) .. 1 (clear) from the ADC counts the firmware reads."""
        from bench.sensors.ir_line import IrParams
        if self._scales is None:
            from bench.record.recorder import default_scales
            self._scales = default_scales()
        s, ir = self._scales["ir_adc"], IrParams()
        volts = (counts - s.zero) * s.lsb + s.si_zero          # Scale.to_si
        return (volts - ir.v_blocked) / (ir.v_clear - ir.v_blocked)

    def _robot(self, t: np.ndarray, cols: dict, sensors) -> None:
        rr, p, n = self._rr, self.params, len(t)
        if not all(k in cols for k in ("gripperA_x", "elbow_x", "ee_x")):
            return
        idx = [rr.TimeColumn(L.TIMELINE, duration=bench_ns(t))]
        link_pts = G.links(cols)
        self.rec.send_columns(L.LINKS, indexes=idx, columns=rr.LineStrips2D.columns(
            strips=link_pts, colors=np.tile(np.array(L.LINK_COLOUR, np.uint8), (n, 1)),
            radii=np.full(n, 0.018, np.float32)))
        self.rec.send_columns(L.JOINTS, indexes=idx, columns=rr.Points2D.columns(
            positions=link_pts.reshape(-1, 2), radii=np.full(3 * n, 0.03, np.float32),
            colors=np.tile(np.array(L.JOINT_COLOUR, np.uint8), (3 * n, 1))).partition([3] * n))
        ca, cb = G.jaw_centres(cols, p)
        zeros = np.zeros(n)
        for path, centre, pos, hold in ((L.GRIPPER_A, ca, cols.get("gripperA_pos", zeros),
                                         cols.get("holding_a", zeros)),
                                        (L.GRIPPER_B, cb, cols.get("gripper_pos", zeros),
                                         cols.get("holding_b", zeros))):
            strips, colours = G.gripper(centre, pos, hold, p)
            self.rec.send_columns(path, indexes=idx, columns=rr.LineStrips2D.columns(
                strips=strips, colors=colours,
                radii=np.full(2 * n, 0.008, np.float32)).partition([2] * n))
        if sensors is not None and "ir_adc" in sensors[1]:
            ts, scols = sensors
            # B's jaw centre at the sensor samples' times (the same frames in lockstep)
            cb_s = np.stack([np.interp(ts, t, cb[:, 0]), np.interp(ts, t, cb[:, 1])], -1)
            from bench.sensors.ir_line import IrParams
            strips, colours = G.ir_beam(cb_s, self._transmission(scols["ir_adc"]), p,
                                        IrParams().beam_height)
            self.rec.send_columns(L.IR_BEAM, indexes=[rr.TimeColumn(L.TIMELINE, duration=bench_ns(ts))],
                                  columns=rr.LineStrips2D.columns(
                                      strips=strips, colors=colours,
                                      radii=np.full(len(ts), 0.005, np.float32)))

    def _state_changes(self, path: str, t: np.ndarray, codes: np.ndarray, names) -> None:
        last = self._hold_last.get(path) if path in self._hold_last else self._fsm_last
        for i in np.flatnonzero(np.diff(np.concatenate([[np.nan if last is None else last], codes])) != 0):
            self.rec.set_time(L.TIMELINE, duration=bench_ns(t[i])[()])
            self.rec.log(path, self._rr.StateChange(state=str(names(int(codes[i])))))
        if len(codes):
            if path in self._hold_last:
                self._hold_last[path] = codes[-1]
            else:
                self._fsm_last = codes[-1]

    def _holds(self, t: np.ndarray, cols: dict) -> None:
        p_c = 1.0 - self.params["d_line"] / self.params["jaw_opening"]
        for path, pos, hold in ((L.HOLD_A, "gripperA_pos", "holding_a"), (L.HOLD_B, "gripper_pos", "holding_b")):
            if pos not in cols:
                continue
            code = np.where(cols.get(hold, np.zeros_like(t)) > 0.5, 2,
                            np.where(cols[pos] >= p_c - 1e-9, 1, 0)).astype(float)
            self._state_changes(path, t, code, HOLD_NAMES.get)

    def _fsm(self, t: np.ndarray, cols: dict) -> None:
        if "fsm_state" not in cols:
            return
        self._state_changes(L.FSM, t, cols["fsm_state"], lambda c: self._fsm_names.get(c, c))
