"""A minimal Foxglove WebSocket protocol client for the tests (independent of foxglove-sdk):
connect, read the advertised channels, subscribe, and decode each message by its advertised
schema (protobuf via google.protobuf from the FileDescriptorSet, json as JSON)."""

from __future__ import annotations

import base64
import json
import struct
import time

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"  # foxglove-sdk >= 0.30 (earlier: foxglove.websocket.v1)


def protobuf_decoder(schema_name: str, schema: str | bytes):
    """A decoder of messages of ``schema_name`` from its FileDescriptorSet (raw, or base64 text as
    the WebSocket protocol advertises it)."""
    raw = base64.b64decode(schema) if isinstance(schema, str) else schema
    fds = descriptor_pb2.FileDescriptorSet.FromString(raw)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))
    return lambda data: cls.FromString(data)


def receive(url: str, topics: set[str], per_topic: int = 3, timeout: float = 60.0, on_subscribed=None):
    """({topic: advertised channel}, {topic: [(log_time_ns, decoded message), ...]}) once every
    topic in ``topics`` has ``per_topic`` messages (AssertionError on timeout). ``on_subscribed()``
    is called once, right after the subscription is sent."""
    channels: dict[str, dict] = {}
    got: dict[str, list] = {t: [] for t in topics}
    sub_topic: dict[int, str] = {}
    decoders: dict[str, object] = {}
    deadline = time.monotonic() + timeout
    with connect(url, subprotocols=[SUBPROTOCOL, "foxglove.websocket.v1"], open_timeout=timeout, max_size=None) as ws:
        while time.monotonic() < deadline:
            if all(len(got[t]) >= per_topic for t in topics):
                break
            msg = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(msg, str):
                obj = json.loads(msg)
                if obj.get("op") == "advertise":
                    subs = []
                    for ch in obj["channels"]:
                        channels[ch["topic"]] = ch
                        if ch["topic"] in topics:
                            sid = len(sub_topic) + 1
                            sub_topic[sid] = ch["topic"]
                            subs.append({"id": sid, "channelId": ch["id"]})
                            if ch["encoding"] == "protobuf":
                                decoders[ch["topic"]] = protobuf_decoder(ch["schemaName"], ch["schema"])
                            else:
                                decoders[ch["topic"]] = json.loads
                    if subs:
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                        if on_subscribed is not None:
                            on_subscribed()
                            on_subscribed = None
                continue
            if msg[0] != 0x01:  # 0x01 message data; others (time, ...) are not ours
                continue
            sid, log_time = struct.unpack_from("<IQ", msg, 1)
            topic = sub_topic.get(sid)
            if topic is not None:
                got[topic].append((log_time, decoders[topic](msg[13:])))
    missing = {t: len(v) for t, v in got.items() if len(v) < per_topic}
    assert not missing, f"not enough messages within {timeout:g} s: {missing}; advertised {sorted(channels)}"
    return channels, got
