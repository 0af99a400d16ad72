"""open_transport chooses by name; bad names, roles and options fail clearly."""

import pytest

from bench.transports import TransportError, open_transport, register_transport, transport_names
from bench.transports.inproc import InprocTransport, inproc_pair
from protocols import codec


def test_known_transports():
    assert {"serial", "zenoh", "can", "inproc"} <= set(transport_names())


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(TransportError) as err:
        open_transport("carrier-pigeon")
    msg = str(err.value)
    assert "carrier-pigeon" in msg
    for name in ("serial", "zenoh", "can", "inproc"):
        assert name in msg


def test_unknown_role():
    with pytest.raises(TransportError, match="role"):
        open_transport("inproc", role="observer")


def test_unknown_option_is_named():
    with pytest.raises(TransportError, match="colour"):
        open_transport("inproc", role="bench", colour="blue")
    with pytest.raises(TransportError, match="speed"):
        open_transport("serial", role="bench", port="/dev/null-nothing", speed=9600)


def test_missing_serial_port_is_a_clear_error():
    with pytest.raises(TransportError, match="a port is required"):
        open_transport("serial", role="bench")
    with pytest.raises(TransportError, match="/dev/does-not-exist"):
        open_transport("serial", role="bench", port="/dev/does-not-exist")


def test_unknown_can_interface_lists_python_can_interfaces():
    with pytest.raises(TransportError, match="socketcan"):
        open_transport("can", role="bench", interface="no-such-bus")


def test_registered_transport_is_opened_by_name():
    register_transport("inproc-alias", InprocTransport)
    a = open_transport("inproc-alias", role="bench", channel="alias-test")
    b = open_transport("inproc", role="firmware", channel="alias-test")
    with a, b:
        msgs = codec.encode("control", {"message": "HEARTBEAT", "hb_counter": 3, "role": 0})
        a.send("control", msgs)
        assert b.recv(1.0) == ("control", msgs)
    assert "inproc-alias" in transport_names()


def test_closed_transport_refuses_use():
    bench, fw = inproc_pair()
    bench.close()
    fw.close()
    with pytest.raises(TransportError, match="closed"):
        bench.send("control", [(0x14, b"\x00")])
