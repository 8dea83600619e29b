"""The JSON-lines control socket: several clients, bad requests, stale sockets, mode 0660."""

from __future__ import annotations

import os
import socket
import stat

import pytest

from cpmctl.errors import CommandError, TransportError
from cpmctl.ipc import JsonLineClient, JsonLineServer, SocketUnavailable, request


def handler(req):
    if req.get("cmd") == "echo":
        return {"echo": req.get("value")}
    if req.get("cmd") == "bad":
        raise CommandError("bad: the value 'x' is not allowed")
    if req.get("cmd") == "bug":
        raise ZeroDivisionError("oops")
    raise CommandError(f"unknown command {req.get('cmd')!r}")


def test_round_trip_and_many_clients(tmp_path):
    path = str(tmp_path / "s.sock")
    with JsonLineServer(path, handler):
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o660
        clients = [JsonLineClient(path) for _ in range(5)]
        for i, c in enumerate(clients):
            assert c.request({"cmd": "echo", "value": i}) == {"echo": i, "ok": True}
        for i, c in enumerate(clients):
            assert c.request({"cmd": "echo", "value": -i})["echo"] == -i
            c.close()
    assert not os.path.exists(path)


def test_bad_requests_get_error_replies(tmp_path):
    path = str(tmp_path / "s.sock")
    with JsonLineServer(path, handler) as srv:
        with socket.socket(socket.AF_UNIX) as s:
            s.connect(path)
            s.sendall(b"{not json\n[1,2]\n\n")
            data = b""
            while data.count(b"\n") < 3:
                data += s.recv(4096)
        lines = data.decode().splitlines()
        assert "not valid JSON" in lines[0]
        assert "must be a JSON object" in lines[1]
        assert "empty request" in lines[2]
        assert request(path, {"cmd": "bad"}) == {"ok": False, "error": "bad: the value 'x' is not allowed"}
        reply = request(path, {"cmd": "bug"})
        assert reply["ok"] is False and "ZeroDivisionError" in reply["error"]
        assert srv.errors == 1
        assert request(path, {"cmd": "echo", "value": 1})["echo"] == 1  # still serving


def test_missing_and_stale_sockets(tmp_path):
    path = str(tmp_path / "gone.sock")
    with pytest.raises(SocketUnavailable, match="no such socket"):
        request(path, {"cmd": "echo"})
    stale = socket.socket(socket.AF_UNIX)
    stale.bind(path)
    stale.close()  # the file stays, nobody listens
    with pytest.raises(SocketUnavailable, match="nothing is listening"):
        request(path, {"cmd": "echo"})
    with JsonLineServer(path, handler):  # a stale socket is replaced
        assert request(path, {"cmd": "echo", "value": 2})["echo"] == 2


def test_refuses_to_replace_a_regular_file_or_a_live_server(tmp_path):
    f = tmp_path / "file"
    f.write_text("data")
    with pytest.raises(TransportError, match="is not a socket"):
        JsonLineServer(str(f), handler).start()
    assert f.read_text() == "data"
    path = str(tmp_path / "live.sock")
    with JsonLineServer(path, handler):
        with pytest.raises(TransportError, match="already serving"):
            JsonLineServer(path, handler).start()


def test_a_server_that_resets_the_connection_mid_request_is_a_transport_error_naming_the_socket(tmp_path):
    import socket as _socket
    import threading as _threading

    from cpmctl import ipc as _ipc
    from cpmctl.errors import TransportError as _TransportError

    path = str(tmp_path / "reset.sock")
    srv = _socket.socket(_socket.AF_UNIX, _socket.SOCK_STREAM)
    srv.bind(path)
    srv.listen(1)

    def reset_after_reading():
        conn, _ = srv.accept()
        conn.recv(10)  # the request is arriving; die without answering, as a killed daemon does: the
        conn.close()  # unread rest makes the kernel reset the connection (ECONNRESET at the client)

    t = _threading.Thread(target=reset_after_reading)
    t.start()
    try:
        with pytest.raises(_TransportError, match=r"reset\.sock: connection lost: "):
            _ipc.request(path, {"cmd": "status", "padding": "x" * 4096}, timeout=5.0)
    finally:
        t.join()
        srv.close()
