"""The reference firmware (C): the echo and the brachiator controller, each a core with no I/O
and thin HALs per rung; built by firmware.build."""
