"""Loopback by default, and no spelling of "every interface" gets through."""

import pytest

from bench.errors import UserInputError
from bench.serve.service import service_config
from bench.transports.endpoints import loopback_endpoint_error


@pytest.mark.parametrize("ep", ["tcp/0.0.0.0:7447", "tcp/0:7447", "tcp/[::]:1", "tcp/[::0]:1",
                                "tcp/[0:0:0:0:0:0:0:0]:1", "udp/[::0]:1", "tcp/[::ffff:0.0.0.0]:1",
                                "tcp/:7447", "tcp/0.0:1"])
def test_every_spelling_of_all_interfaces_is_refused(ep):
    assert "all interfaces" in (loopback_endpoint_error(ep) or "")


@pytest.mark.parametrize("ep", ["tcp/127.0.0.1:7447", "tcp/[::1]:7447", "tcp/localhost:7447"])
def test_loopback_is_accepted(ep):
    assert loopback_endpoint_error(ep) is None


def test_a_zenoh_config_without_listen_listens_nowhere(tmp_path):
    f = tmp_path / "lab.json5"
    f.write_text('{ connect: { endpoints: ["tcp/127.0.0.1:17480"] } }\n')
    assert service_config("unused", f).get_json("listen/endpoints") == "[]"
    bad = tmp_path / "all.json5"
    bad.write_text('{ listen: { endpoints: ["tcp/[::]:17481"] } }\n')
    with pytest.raises(UserInputError, match="all interfaces"):
        service_config("unused", bad)


def test_a_restarted_service_numbers_its_runs_on(tmp_path):
    from bench.serve.service import _last_run_number
    runs = tmp_path / "runs"
    assert _last_run_number(runs) == 0
    (runs / "r0007-damper").mkdir(parents=True)
    (runs / "r0002-dither-2").mkdir()
    (runs / "notes").mkdir()
    assert _last_run_number(runs) == 7
