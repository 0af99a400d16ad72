"""A scenario's [firmware] table as the core's configuration, and a setting that is accepted
must act: checked against the core's field table and the law the rest selects, before any run.

    firmware_config(scn.firmware, plant, frame_rate)   # bra_config_t field -> value
    setting_error(scn.firmware)                        # None, or (scenario key, why)

The reference core's brachiation law is chosen by `ctrl_mode` (bra_config.h): in brachiate mode
under ctrl_mode 1 (the time-varying LQR, the default) the PID's gains (`gains`, `pid_*`) are
never read; under ctrl_mode 0 or in position and idle modes the LQR's `lqr_*` fields are not.
"""

from __future__ import annotations

from bench.errors import UserInputError

PID_PREFIX, LQR_PREFIX = "pid_", "lqr_"
FIRMWARE_MODES = {"brachiate": 0, "position": 1, "idle": 2}    # bra_config_t's mode
BRACHIATE = FIRMWARE_MODES["brachiate"]


def preactuation_lead(plant: dict, frame_rate: float) -> float:
    """The pre-actuation lead for the gripper the firmware drives: the time its servo takes to
    close onto the conductor (t_close x (1 - d_line/jaw_opening)) plus one frame of reaction."""
    return plant["t_close"] * (1.0 - plant["d_line"] / plant["jaw_opening"]) + 1.0 / frame_rate


def firmware_config(firmware: dict, plant: dict | None = None, frame_rate: float = 100.0) -> dict:
    """The core's configuration fields (bra_config_t names) from a scenario's [firmware] table.

    `plant` (the run's full parameter set) configures the firmware for its own gripper: with
    pre-actuation on, its lead comes from the gripper's closing time unless the table sets it.
    """
    out: dict = {}
    mode = firmware.get("mode")
    if mode is not None:
        out["mode"] = FIRMWARE_MODES[mode] if isinstance(mode, str) else int(mode)
    if firmware.get("pre_actuation") is not None:
        out["preact_enable"] = int(bool(firmware["pre_actuation"]))
    for k, v in (firmware.get("gains") or {}).items():
        out[f"pid_{k}"] = v
    for k, v in (firmware.get("config") or {}).items():
        out[k] = v
    if out.get("preact_enable") and "preact_lead_s" not in out and plant is not None:
        out["preact_lead_s"] = preactuation_lead(plant, frame_rate)
    return out



def _given(firmware: dict) -> dict[str, str]:
    """Core field -> the scenario key that set it (`config` over `gains`, as firmware_config)."""
    out = {PID_PREFIX + k: f"firmware.gains.{k}" for k in (firmware.get("gains") or {})}
    out.update({k: f"firmware.config.{k}" for k in (firmware.get("config") or {})})
    return out


def setting_error(firmware: dict, lib=None) -> tuple[str, str] | None:
    """(key, why) for the first setting the core does not have or would never read."""
    from bench.firmware.core import Config, load_library
    lib = lib or load_library()
    given = _given(firmware)
    config = Config(lib)
    for name, value in firmware_config(firmware).items():
        try:
            config[name] = value
        except UserInputError as exc:
            return given.get(name, f"firmware.{name}"), str(exc)
    if (bad := lib.bra_config_check(config.buf)):      # the core's cross-field rules
        name = list(config.fields)[bad - 1]
        return given.get(name, f"firmware.{name}"), (f"{config[name]!r} is refused by the core's configuration check "
                     f"(bra_config_check; docs/firmware.md gives each field's range)")
    mode, law = config["mode"], config["ctrl_mode"]
    lqr = mode == BRACHIATE and law == 1
    for name, key in given.items():
        if lqr and name.startswith(PID_PREFIX):
            return key, (
                "the PID's setting is never read by brachiation under ctrl_mode 1 (the "
                "time-varying LQR); set firmware.config.ctrl_mode = 0 for the thesis's PID law")
        if not lqr and name.startswith(LQR_PREFIX):
            why = "ctrl_mode 0 (the thesis's PID law)" if mode == BRACHIATE else \
                f"{firmware.get('mode', 'this')} mode"
            return key, (
                f"the LQR's setting is never read under {why}; it acts only in brachiate mode "
                f"with ctrl_mode = 1")
    return None
