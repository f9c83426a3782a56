"""Events served over TCP: every client connected gets every line, a gone one is dropped."""

import json
import socket
import time

from topicutils.live.serve import EventServer


def _wait(condition, seconds: float = 5.0):
    end = time.monotonic() + seconds
    while not condition() and time.monotonic() < end:
        time.sleep(0.01)
    return condition()


def test_every_client_reads_every_event_and_a_gone_client_is_dropped():
    with EventServer() as server:
        first, second = (socket.create_connection(server.address, timeout=5) for _ in range(2))
        assert _wait(lambda: server.clients == 2)
        for k in range(3):
            server.send({"event": "decision", "k": k})
        for client in (first, second):
            lines = b""
            while lines.count(b"\n") < 3:
                lines += client.recv(4096)
            assert [json.loads(line)["k"] for line in lines.splitlines()] == [0, 1, 2]
        first.close()
        assert _wait(lambda: server.clients == 1)
        server.send({"event": "decision", "k": 3})  # the one left still reads
        assert json.loads(second.recv(4096).splitlines()[0])["k"] == 3
        second.close()
