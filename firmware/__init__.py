"""The reference firmware (C): a core with no I/O and thin HALs per rung; built by firmware.build."""
