"""The bench <-> firmware protocol: one DBC (brachiator.dbc) from which the Python codec
(codec, messages_gen) and the C codec (c/) are generated; frame payloads and CAN regrouping
(frames); COBS + CRC-16 serial framing (serial_framing). See docs/protocol.md.

Regenerate after editing the DBC: ``python -m protocols.generate`` (``--check`` in CI).
"""
