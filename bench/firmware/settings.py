"""A firmware setting that is accepted must act: [firmware] checked against the core's field
table and against the law the rest of the configuration selects, before any run.

    setting_error(scn.firmware)    # None, or (scenario key, why)

The reference core's brachiation law is chosen by `ctrl_mode` (bra_config.h): in brachiate mode
under ctrl_mode 1 (the time-varying LQR, the default) the PID's gains (`gains`, `pid_*`) are
never read; under ctrl_mode 0 or in position and idle modes the LQR's `lqr_*` fields are not.
"""

from __future__ import annotations

from bench.errors import UserInputError

PID_PREFIX, LQR_PREFIX = "pid_", "lqr_"
BRACHIATE = 0


def _origin(firmware: dict, field: str) -> str:
    """The scenario key a core field came from."""
    if field.startswith(PID_PREFIX) and field[len(PID_PREFIX):] in (firmware.get("gains") or {}):
        return f"firmware.gains.{field[len(PID_PREFIX):]}"
    return f"firmware.config.{field}"


def _given(firmware: dict) -> list[str]:
    return [PID_PREFIX + k for k in (firmware.get("gains") or {})] + \
        list(firmware.get("config") or {})


def setting_error(firmware: dict, lib=None) -> tuple[str, str] | None:
    """(key, why) for the first setting the core does not have or would never read."""
    from bench.firmware.core import Config, load_library
    from bench.loop.runner import firmware_config
    lib = lib or load_library()
    fields = firmware_config(firmware)
    config = Config(lib)
    for name, value in fields.items():
        try:
            config[name] = value
        except UserInputError as exc:
            key = _origin(firmware, name) if name in _given(firmware) else f"firmware.{name}"
            return key, str(exc)
    if (bad := lib.bra_config_check(config.buf)):      # the core's cross-field rules
        name = list(config.fields)[bad - 1]
        key = _origin(firmware, name) if name in _given(firmware) else f"firmware.{name}"
        return key, (f"{config[name]!r} is refused by the core's configuration check "
                     f"(bra_config_check; docs/firmware.md gives each field's range)")
    mode, law = config["mode"], config["ctrl_mode"]
    lqr = mode == BRACHIATE and law == 1
    for name in _given(firmware):
        if lqr and name.startswith(PID_PREFIX):
            return _origin(firmware, name), (
                "the PID's setting is never read by brachiation under ctrl_mode 1 (the "
                "time-varying LQR); set firmware.config.ctrl_mode = 0 for the thesis's PID law")
        if not lqr and name.startswith(LQR_PREFIX):
            why = "ctrl_mode 0 (the thesis's PID law)" if mode == BRACHIATE else \
                f"{firmware.get('mode', 'this')} mode"
            return _origin(firmware, name), (
                f"the LQR's setting is never read under {why}; it acts only in brachiate mode "
                f"with ctrl_mode = 1")
    return None
