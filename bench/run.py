"""One scenario at one rung: build the plant and sensors, open the firmware, run the loop, judge.

    verdict = run_scenario(load("scenarios/damper.toml"), "sil", Path("runs/damper"))

The run folder gets the resolved scenario (scenario.toml), the record (run.mcap: the one archive,
written live by the recorder; bench.record.open_run reads it back), verdict.json and junit.xml;
run.rrd only when asked (a live viewer, or `rrd=True`: made from run.mcap after the run). File
names: bench.loop.schema. A firmware that is lost fails the verdict whatever the measurements say;
the measurements are still computed on the record up to that moment.
"""

from __future__ import annotations

import time
from dataclasses import fields
from pathlib import Path
from typing import Callable

from bench.errors import RunFailure, UserInputError
from bench.files import check_owned_dir, owned_dir, write_text
from bench.loop.engine import Loop
from bench.loop.types import BenchClock, FirmwareFault, LoopConfig
from bench.loop.plant_events import event_line
from bench.loop.plant_side import PlantSide
from bench.loop.schema import ARCHIVE_FILE, RUN_FILES, SCENARIO_FILE  # noqa: F401 (API)
from bench.loop.rungs import open_rung, parse_rung
from bench.record.recorder import McapRecorder   # (imported here: a run's wall_s is its work)
from bench.verdict import Verdict, evaluate
from bench.firmware.settings import firmware_config



# The plant's inputs at initialisation: gripper B closed, so a start on the line (or in the
# start clamp, start_held) starts held.
INITIAL_INPUTS = {"gripper_cmd": True}



def _plant_events(plant, until: float) -> list[str]:
    """The FMU's event log (catches, collisions, let-gos), as 't=... s: what', up to bench time
    `until` (a run a listener ended has stepped the plant a block further: bench.loop.engine)."""
    out = []
    for line in plant.log:
        text = str(line)
        if "logEvents" in text:
            event = text.split("logEvents:", 1)[1].strip()
            timed = event_line(event)
            if timed is None or timed[0] <= until + 1e-9:
                out.append(event)
    return out


def _split_faults(faults):
    """(firmware faults for the loop, transport faults for the rung's transport)."""
    fw = [FirmwareFault(f.kind, float(f.start), float(f.duration) if f.kind == "freeze_firmware" else 0.0)
          for f in faults if f.layer == "firmware"]
    return fw, [f for f in faults if f.layer == "transport"]



def scenario_inputs(scn) -> list[Path]:
    """The files a scenario was read from (its own, its --faults files, its plant.params_file):
    a run folder holds none of them."""
    files = (scn.path, *(f.path for f in scn.origin.fault_files),
             scn.notes.get("plant.params_file"))
    return [Path(f) for f in files if f is not None]


def check_run_folder(out_dir, inputs, *, replace: bool = False, flag: str = "--out") -> Path:
    """Before any work: `out_dir` can take a run (bench.files.check_owned_dir with RUN_FILES)."""
    return check_owned_dir(out_dir, flag=flag, inputs=inputs, own_files=RUN_FILES, replace=replace)


def run_scenario(scn, rung: str, out_dir: Path, *, replace: bool = False, **options) -> Verdict:
    """Run `scn` at `rung` into the run folder `out_dir` and judge it (options: _run_in's).

    The folder is locked while the run writes it (bench.files.owned_dir: a second run on it is
    refused), and must be empty, or with `replace` hold only an earlier run's files (RUN_FILES),
    which are deleted first; it may hold none of the scenario's files."""
    preflight(scn, rung)   # before the folder is made: a typo leaves no folder behind
    with owned_dir(out_dir, inputs=scenario_inputs(scn), own_files=RUN_FILES,
                   replace=replace) as out_dir:
        write_text(out_dir / SCENARIO_FILE, scn.to_toml())
        return _run_in(scn, rung, out_dir, **options)


def run_sample(scn, rung: str, workdir: Path, plant=None, **options) -> Verdict:
    """Run and judge `scn` with nothing written (no scenario.toml, archive or verdict; the
    folder `workdir` takes only what a firmware process writes): a campaign's sample, whose
    row is all it keeps. `plant`: an instance to run on, already at the scenario's start
    (`new_plant(scn)`, or `Plant.restart(scn.plant_parameters)`), left open for the next; the
    caller ran `preflight` (a sample differs from its campaign's scenario in [plant] and
    [start] values only, which preflight does not read). Options: _run_in's."""
    return _run_in(scn, rung, Path(workdir), record=False, plant=plant, write=False, **options)


def new_plant(scn):
    """The plant instance a run of `scn` starts on."""
    from bench.plant import Plant, default_fmu_path
    return Plant(default_fmu_path(), step=scn.plant_step, parameters=scn.plant_parameters,
                 inputs=INITIAL_INPUTS)


def _run_in(scn, rung: str, out_dir: Path, *, realtime: bool | None = None,
            progress: Callable[[int, int], None] | None = None,
            loop_options: dict | None = None, record: bool = True,
            listeners: list | None = None, stop=None, dashboard: dict | None = None,
            on_start: Callable | None = None, rrd: bool = False, plant=None,
            write: bool = True) -> Verdict:
    """Run `scn` at `rung` into `out_dir` and judge it.

    record: write the MCAP archive (every run does by default); dashboard: options of the live
    viewer (spawn / serve / web_port; it writes run.rrd as it goes); rrd: make run.rrd from the
    archive after the run (no viewer); listeners: more loop listeners; stop: a threading.Event
    that ends the run at the next frame; on_start(dashboard_listener); plant: run_sample's;
    write: verdict.json and junit.xml into `out_dir`.
    """
    from bench.plant import parameter_defaults

    fw_faults, link_faults = _split_faults(scn.faults)
    cfg = loop_config(scn, realtime, loop_options)
    wall0 = time.monotonic()
    own_plant = plant is None
    if own_plant:
        plant = new_plant(scn)
    sinks: list = []
    try:
        suite = scn.sensor_suite()
        sinks = _sinks(scn, rung, cfg, out_dir, plant, suite, record, dashboard)
        dash = next((k for k in sinks if getattr(k, "name", "") == "dashboard"), None)
        if on_start is not None and dash is not None:
            on_start(dash)
        plant_full = {**parameter_defaults(), **scn.plant_parameters}
        clock = BenchClock()
        link = open_rung(rung, firmware_config(scn.firmware, plant_full, scn.frame_rate), out_dir,
                         link_faults, clock=clock, seed=scn.seed)
        try:
            result = Loop(PlantSide(plant, suite, 1.0 / scn.frame_rate), link, cfg, fw_faults,
                          progress, listeners=[*sinks, *(listeners or [])], clock=clock,
                          stop=stop, fault_windows=[(f.start, f.end, f.kind, f.target, f.layer)
                                                    for f in scn.faults if f.layer != "firmware"]
                          ).run()
        finally:
            link.close()
        plant_events = _plant_events(plant, result.bench_s)
    except BaseException:
        for sink in sinks:   # the archive and the .rrd stay readable up to the failure
            _close_quietly(sink)
        raise
    finally:
        if own_plant:
            plant.close()
    try:
        verdict = _judge(scn, rung, result, plant_events, cfg, wall0)
        closing = None
        for sink in sinks:   # every sink gets the verdict and is closed, whatever fails
            try:
                sink.verdict(verdict.to_json())
                sink.close()
            except Exception as exc:  # noqa: BLE001 - reported as the run's failure below
                closing = closing or f"{getattr(sink, 'name', type(sink).__name__)}: {exc}"
                _close_quietly(sink)
        if closing and not verdict.run_failed:   # an archive that did not close is no pass
            verdict.run_failed, verdict.reason = True, f"run stopped: {closing}"
        if write:
            verdict.write(out_dir)
        if rrd and record and not dashboard and not closing:
            from dashboards import log_run   # rerun's recording, from the archive just closed
            log_run(out_dir)
    except OSError as exc:
        for sink in sinks:
            _close_quietly(sink)
        raise RunFailure(f"{out_dir}: cannot write the run folder: "
                         f"{exc.strerror or exc}") from None
    return verdict


def preflight(scn, rung: str) -> None:
    """What can be checked before a run, so a typo costs no run (and no half-written folder): the
    rung, the faults it can do, and every measurement's channels, units and named values."""
    from bench.loop.record import empty_record
    from bench.loop.schema import RUN_SCALARS
    from bench.loop.rungs import RUNGS, RungError
    from bench.plant import plant_variables
    from bench.verdict.measurements import check, resolve_equals
    rung_def, _ = parse_rung(rung)
    if rung_def.reference:   # a build older than its sources: say how to rebuild, run nothing
        from bench.firmware import firmware_paths
        firmware_paths()
    fw_faults, link_faults = _split_faults(scn.faults)
    where = f"{scn.path}: " if scn.path else ""
    if fw_faults and not rung_def.owns_process:
        raise RungError(f"{where}{', '.join(sorted({f.kind for f in fw_faults}))}: the bench can "
                        f"kill or freeze only a firmware whose process it owns "
                        f"({', '.join(r.name for r in RUNGS.values() if r.owns_process)}), "
                        f"not {rung}")
    if link_faults and rung_def.name == "sil":
        raise RungError(f"{where}{', '.join(sorted({f.kind for f in link_faults}))}: transport "
                        f"faults need a transport; the sil rung has none (use process, zenoh, "
                        f"serial:PORT or can:...)")
    from bench.firmware.settings import setting_error
    if (bad := setting_error(scn.firmware)):
        raise UserInputError(f"{where}{bad[0]}: {bad[1]}")
    variables = plant_variables()
    rec = empty_record([n for n, v in variables.items() if v.causality == "output"], variables)
    rec.scalars = {k: 0.0 for k in RUN_SCALARS}
    for i, m in enumerate(scn.measurements):
        try:
            check(m, rec, f"measurements[{i}] ({m.name})")
            if isinstance(m.equals, str):
                resolve_equals(m, rec)
        except UserInputError as exc:
            raise type(exc)(f"{where}{exc}") from None


def loop_config(scn, realtime: bool | None = None, loop_options: dict | None = None) -> LoopConfig:
    """The loop's configuration from the scenario's [scenario] and [loop] tables."""
    loop_section = scn.values.get("loop", {})
    given = {**loop_section, **dict(loop_options or {})}
    tunable = {f.name for f in fields(LoopConfig)} - {"frame_rate", "duration", "realtime"}
    return LoopConfig(frame_rate=scn.frame_rate, duration=scn.duration,
                      realtime=scn.realtime if realtime is None else realtime,
                      **{k: v for k, v in given.items() if k in tunable})


def _sinks(scn, rung, cfg, out_dir, plant, suite, record, dashboard) -> list:
    """[MCAP recorder, rerun dashboard] as asked: the archive with `record`, the dashboard (and
    rerun's import) only with a live viewer; the viewer starts here, before the run, so a missing
    display is an error before any work."""
    sinks: list = []
    if record:
        sinks.append(McapRecorder(out_dir / ARCHIVE_FILE,
                                  {"scenario": scn.name, "seed": scn.seed, "rung": rung,
                                   "mode": "realtime" if cfg.realtime else "lockstep"},
                                  scales=suite.scales, parameters=plant.parameters,
                                  close_on_end=False))
    if dashboard:
        from dashboards import RerunListener
        from dashboards.layout import limit_lines
        try:
            sinks.append(RerunListener(out_dir, parameters=plant.parameters, scales=suite.scales,
                                       title=f"{scn.name} @ {rung}",
                                       limits=limit_lines(scn.measurements, scn.duration),
                                       **dashboard))
        except BaseException:
            for sink in sinks:
                _close_quietly(sink)
            raise
    return sinks


def _close_quietly(sink) -> None:
    try:
        sink.close()
    except Exception:  # noqa: BLE001 - closing after a failure must not hide the failure
        pass


def _judge(scn, rung, result, plant_events, cfg, wall0) -> Verdict:
    measured = evaluate(scn.measurements, result.record)
    reason = result.reason
    if not result.lost and not all(m.passed for m in measured):
        # say what happened to the robot, in the plant's own words (a collision, a miss, a fall)
        bad = [e for e in plant_events
               if any(w in e for w in ("collision", "miss", "overload", "detach"))]
        if bad:
            reason = "plant: " + "; ".join(bad[:2])
    return Verdict(scn.name, rung, scn.seed, measured, reason=reason, run_failed=result.lost,
                   bench_s=result.bench_s, wall_s=time.monotonic() - wall0,
                   answers=result.answers.to_json(),
                   extra={"record_sha256": result.record.digest() if cfg.keep_frames else None,
                          "plant_events": plant_events,
                          "mode": "realtime" if cfg.realtime else "lockstep",
                          "frames": result.frames})
