"""A small client of Foxglove's WebSocket protocol (subprotocol ``foxglove.sdk.v1``), as the app is one.

For ``tov_bench --session --foxglove`` (a viewer beside the session) and the tests. Written from
the protocol's specification, independently of the server (``foxglove-sdk``): JSON text frames
for the control messages (``serverInfo``, ``advertise``, ``subscribe``, client ``advertise``),
binary frames for the data (server message data: opcode 1, uint32 subscription id, uint64 log
time, payload; client message data: opcode 1, uint32 client channel id, payload; little endian).
"""
from __future__ import annotations

import asyncio
import json
import struct

import websockets

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 1
CLIENT_MESSAGE_DATA = 1


class FoxgloveClient:
    """Connects, reads the server's info and channels, subscribes, collects message data."""

    def __init__(self, url: str):
        self.url = url
        self.info: dict | None = None
        self.channels: dict[str, dict] = {}  # topic -> advertised channel
        self.messages: dict[str, list[tuple[int, bytes]]] = {}  # topic -> (log time, payload)
        self._subscriptions: dict[int, str] = {}
        self._socket = None
        self._reader = None

    async def __aenter__(self) -> "FoxgloveClient":
        self._socket = await websockets.connect(self.url, subprotocols=[SUBPROTOCOL], max_size=None)
        self._reader = asyncio.create_task(self._read())
        return self

    async def __aexit__(self, *exc) -> None:
        await self._socket.close()
        self._reader.cancel()

    async def _read(self) -> None:
        async for frame in self._socket:
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "serverInfo":
                    self.info = message
                elif message["op"] == "advertise":
                    self.channels.update({c["topic"]: c for c in message["channels"]})
            elif frame[0] == MESSAGE_DATA:
                subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                topic = self._subscriptions.get(subscription)
                if topic is not None:
                    self.messages.setdefault(topic, []).append((log_time, frame[13:]))

    async def wait_for(self, condition, timeout: float) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while not condition():
            if loop.time() > deadline:
                raise TimeoutError(f"{self.url}: condition not met within {timeout} s")
            await asyncio.sleep(0.05)

    async def subscribe(self, topics: list[str]) -> None:
        subscriptions = []
        for topic in topics:
            subscription = len(self._subscriptions) + 1
            self._subscriptions[subscription] = topic
            subscriptions.append({"id": subscription, "channelId": self.channels[topic]["id"]})
        await self._socket.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    async def advertise(self, channel_id: int, topic: str, encoding: str, schema_name: str) -> None:
        await self._socket.send(json.dumps({"op": "advertise", "channels": [
            {"id": channel_id, "topic": topic, "encoding": encoding, "schemaName": schema_name}]}))

    async def publish(self, channel_id: int, payload: bytes) -> None:
        await self._socket.send(struct.pack("<BI", CLIENT_MESSAGE_DATA, channel_id) + payload)
