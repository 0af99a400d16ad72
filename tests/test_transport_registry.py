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


# -- options declared once -----------------------------------------------------------------------
import argparse  # noqa: E402
import re  # noqa: E402
from pathlib import Path  # noqa: E402

from bench.errors import RunFailure, UserInputError  # noqa: E402
from bench.transports import (TRANSPORT_NAMES, TransportIOError, TransportOpenError,  # noqa: E402
                              TransportOptionError, parse_options)
from bench.transports.options import (OPTIONS, add_transport_arguments, option_argv,  # noqa: E402
                                      options_from_args)

DOCS = Path(__file__).resolve().parents[1] / "docs" / "transports.md"


def test_one_list_of_names_behind_every_use():
    assert TRANSPORT_NAMES == tuple(OPTIONS) == ("serial", "zenoh", "can", "inproc")
    parser = argparse.ArgumentParser()
    add_transport_arguments(parser)
    choices = next(a.choices for a in parser._actions if a.dest == "transport")
    assert tuple(choices) == TRANSPORT_NAMES
    assert transport_names()[:4] == list(TRANSPORT_NAMES)


@pytest.mark.parametrize("mapping, key, message", [
    ({"sped": 9600}, "sped", "unknown option for serial"),
    ({"baud": 0}, "baud", ">= 1"),
    ({"baud": 9600.0}, "baud", "whole number"),
    ({"baud": True}, "baud", "whole number"),
    ({"port": ""}, "port", "empty"),
    ({"rtscts": "yes"}, "rtscts", "true or false"),
])
def test_parse_options_names_where_and_key(mapping, key, message):
    with pytest.raises(TransportOptionError) as err:
        parse_options("serial", mapping, "scenario.toml: transport")
    assert str(err.value).startswith(f"scenario.toml: transport.{key}: ")
    assert message in str(err.value)
    assert isinstance(err.value, UserInputError)


def test_parse_options_of_each_transport():
    assert parse_options("serial", {"port": "/dev/ttyUSB0", "baud": 115200}, "t").baud == 115200
    z = parse_options("zenoh", {"endpoint": "tcp/127.0.0.1:7000", "mode": "connect"}, "t")
    assert (z.endpoint, z.mode, z.bench_id) == ("tcp/127.0.0.1:7000", "connect", "default")
    with pytest.raises(TransportOptionError, match=r"t\.mode: must be one of listen, connect"):
        parse_options("zenoh", {"mode": "both"}, "t")
    with pytest.raises(TransportOptionError, match=r"t\.endpoint: .*all interfaces"):
        parse_options("zenoh", {"endpoint": "tcp/0.0.0.0:7447"}, "t")
    c = parse_options("can", {"interface": "virtual", "bus_options": {"receive_own_messages": False}}, "t")
    assert c.bus_kwargs() == {"receive_own_messages": False}
    with pytest.raises(TransportOptionError, match=r"t\.bitrate: must be >= 1"):
        parse_options("can", {"bitrate": -5}, "t")
    with pytest.raises(TransportOptionError, match=r"t\.interface: unknown python-can"):
        parse_options("can", {"interface": "pigeon"}, "t")
    assert parse_options("inproc", {}, "t").channel == "default"
    with pytest.raises(TransportOpenError, match="unknown transport 'usb'"):
        parse_options("usb", {}, "t")


@pytest.mark.parametrize("argv", [
    ["--transport", "serial", "--port", "/dev/ttyUSB0", "--baud", "115200", "--rtscts"],
    ["--transport", "zenoh", "--endpoint", "tcp/127.0.0.1:7001", "--zenoh-mode", "connect",
     "--bench-id", "rig2", "--zenoh-congestion", "drop"],
    ["--transport", "can", "--interface", "socketcan", "--port", "vcan0", "--bitrate", "500000",
     "--can-option", "receive_own_messages=false", "--baud", "115200"],
])
def test_flags_round_trip_through_the_declaration(argv):
    """What a child echo peer is started with means the same options as its parent's."""
    parser = argparse.ArgumentParser()
    add_transport_arguments(parser)
    opts = options_from_args(parser.parse_args(argv))
    again = options_from_args(parser.parse_args(option_argv(opts)))
    assert again == opts and again != type(opts)()  # the flags were not all defaults


def test_docs_show_each_transports_declared_signature():
    text = DOCS.read_text()
    for name, cls in OPTIONS.items():
        assert f"`{cls.signature()}`" in text, f"docs/transports.md: {name}'s signature is stale"


def test_errors_split_by_phase():
    with pytest.raises(TransportOpenError) as err:
        open_transport("serial", role="bench", port="/dev/does-not-exist")
    assert isinstance(err.value, UserInputError)
    bench, fw = inproc_pair()
    bench.close()
    fw.close()
    with pytest.raises(TransportIOError) as err:
        bench.recv(0.01)
    assert isinstance(err.value, RunFailure) and not isinstance(err.value, UserInputError)


def test_recv_reports_when_the_frame_arrived():
    import time

    from bench.faults.injector import FaultyTransport

    bench, fw = inproc_pair()
    with bench, fw:
        msgs = [(0x14, bytes([0, 1, 0, 0, 0]))]
        t0 = time.monotonic()
        fw.send("control", msgs)
        time.sleep(0.05)
        got = bench.recv(1.0)
        assert got == ("control", msgs)  # still a (kind, msgs) pair ...
        kind, back = got
        assert t0 <= got.t_recv <= t0 + 0.04  # ... stamped on arrival, not on collection
        late = FaultyTransport(bench, recv={"latency": 0.1})
        t1 = time.monotonic()
        fw.send("control", msgs)
        got = late.recv(1.0)
        assert got.t_recv >= t1 + 0.1  # a delayed frame arrives when it is due
