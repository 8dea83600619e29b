"""make_link: the transport is a config entry; bad entries are ConfigErrors naming the key."""

from __future__ import annotations

import pytest

import firmware_protocol as fp
from cpmctl.errors import ConfigError
from cpmctl.transport import CanLink, SerialLink, SlcanPtyAdapter, make_link

pytestmark = pytest.mark.usefixtures("no_leaked_links")


def test_serial_from_a_mapping_opens_and_works():
    link = make_link({"kind": "serial", "port": "loop://", "baudrate": 115200})
    assert isinstance(link, SerialLink) and not link.is_open
    assert (link.url, link.baudrate) == ("loop://", 115200)
    with link:
        link.send(fp.encode(fp.Heartbeat(1)))
        assert fp.decode(link.recv(1.0)) == fp.Heartbeat(1)


def test_can_from_a_mapping_with_the_transport_alias():
    link = make_link({"transport": "can", "can_interface": "virtual", "can_channel": "cfg-x"})
    assert isinstance(link, CanLink)
    assert (link.interface, link.channel, link.bitrate) == ("virtual", "cfg-x", None)


def test_slcan_options_reach_python_can():
    with SlcanPtyAdapter() as adapter:
        link = make_link({"kind": "can", "can_interface": "slcan", "can_channel": adapter.slave_path,
                          "can_bitrate": 1_000_000, "can_options": {"sleep_after_open": 0}})
        with link:
            link.send(fp.encode(fp.Heartbeat(7)))
            assert adapter.recv(2.0) == fp.encode(fp.Heartbeat(7))
        assert adapter.core.bitrate_code == 8  # python-can sent S8 for 1 Mbit/s


def test_the_controller_config_object_is_accepted():
    runtime = pytest.importorskip("cpmctl.config.runtime")
    link = make_link(runtime.TransportConfig())
    assert isinstance(link, SerialLink) and link.url == "/dev/ttyUSB0"
    can_link = make_link(runtime.TransportConfig(kind="can"))
    assert isinstance(can_link, CanLink)
    assert (can_link.interface, can_link.channel, can_link.bitrate) == ("socketcan", "can0",
                                                                          1_000_000)


@pytest.mark.parametrize("cfg,text", [
    ({"kind": "serial", "port": "loop://", "speed": 9600},
     "controller.yaml: transport.speed: unknown key"),
    ({"kind": "usb", "port": "x"}, "controller.yaml: transport.kind: must be 'can' or 'serial', got 'usb'"),
    ({}, "controller.yaml: transport.kind: must be 'can' or 'serial', got None"),
    ({"kind": "serial", "port": ""}, "controller.yaml: transport.port: must be a device path or URL"),
    ({"kind": "serial", "port": "loop://", "baudrate": True},
     "controller.yaml: transport.baudrate: must be an int > 0, got True"),
    ({"kind": "can", "can_interface": "virtual"},
     "controller.yaml: transport.can_channel: must be a non-empty string, got None"),
    ({"kind": "can", "can_interface": "virtual", "can_channel": "x", "can_bitrate": -5},
     "controller.yaml: transport.can_bitrate: must be an int > 0, got -5"),
    ({"kind": "can", "can_interface": "virtual", "can_channel": "x", "can_options": [1]},
     "controller.yaml: transport.can_options: must be a mapping, got [1]"),
    ({"kind": "can", "transport": "serial"}, "controller.yaml: transport.kind: kind and transport disagree"),
])
def test_bad_config_names_file_key_and_rule(cfg, text):
    with pytest.raises(ConfigError) as err:
        make_link(cfg, source="controller.yaml")
    assert str(err.value).startswith(text)
