"""A Foxglove WebSocket client for tests (the ``websockets`` library): it
speaks the protocol the Foxglove app speaks to the SDK's server (JSON
``serverInfo``/``advertise`` from the server, ``subscribe`` from the client,
binary message data: opcode 1, subscription id, log time, CDR payload)."""
from __future__ import annotations

import asyncio
import json
import struct

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 1


async def _collect(url: str, until, timeout: float) -> tuple[dict[str, dict], list[tuple[str, int, bytes]]]:
    from websockets.asyncio.client import connect

    received: list[tuple[str, int, bytes]] = []
    channels: dict[str, dict] = {}
    by_sub: dict[int, str] = {}
    async with asyncio.timeout(timeout):
        async with connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
            while True:
                frame = await ws.recv()
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] == "advertise":
                        subs = []
                        for ch in msg["channels"]:
                            if ch["topic"] not in channels:
                                channels[ch["topic"]] = ch
                                by_sub[len(by_sub) + 1] = ch["topic"]
                                subs.append({"id": len(by_sub), "channelId": ch["id"]})
                        if subs:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    continue
                if frame[0] != MESSAGE_DATA:
                    continue
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                received.append((by_sub[sub], log_time, bytes(frame[13:])))
                if until(received):
                    return channels, received


def collect(url: str, until, timeout: float = 60.0):
    """Connect to ``url``, subscribe every advertised channel (as the app
    with the repo's layout does) and take the messages until ``until(received)`` is true (``received``:
    [(topic, log time, CDR bytes)] in arrival order); (channels by topic,
    received). TimeoutError after ``timeout`` seconds in all."""
    return asyncio.run(_collect(url, until, timeout))
