"""Slow clients over real sockets: idle connections, unfinished headers and trickling bodies are cut off in
bounded time, while the server keeps answering others. Short limits (set in the environment) keep it fast."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import httpx
import pytest
from api_support import Served, serving

pytestmark = pytest.mark.db

HEADER_TIMEOUT_S = 1.5
BODY_IDLE_S = 1.5
GRACE_S = 1.0
SOCKETS = 60


@pytest.fixture(scope="module")
def served(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("OCTONAV_HEADER_TIMEOUT_S", str(HEADER_TIMEOUT_S))
        patch.setenv("OCTONAV_KEEP_ALIVE_TIMEOUT_S", "1")
        patch.setenv("OCTONAV_BODY_IDLE_TIMEOUT_S", str(BODY_IDLE_S))
        patch.setenv("OCTONAV_BODY_GRACE_S", str(GRACE_S))
        patch.setenv("OCTONAV_BODY_MIN_RATE_BYTES_S", "1000")
        with serving(database_url, tmp_path_factory) as started:
            yield started


def connect(base_url: str) -> socket.socket:
    host, port = base_url.removeprefix("http://").split(":")
    sock = socket.create_connection((host, int(port)), timeout=10)
    return sock


def closed_within(sock: socket.socket, seconds: float) -> bytes:
    """What the server sent before it closed ``sock``; fails when it is still open after ``seconds``."""
    sock.settimeout(seconds)
    received = b""
    try:
        while chunk := sock.recv(65536):
            received += chunk
    except TimeoutError:
        pytest.fail(f"still open after {seconds} s; received {received[:200]!r}")
    except ConnectionResetError:
        pass
    return received


def test_idle_and_unfinished_header_sockets_are_closed_and_others_are_served(base_url: str) -> None:
    began = time.monotonic()
    idle = [connect(base_url) for _ in range(SOCKETS)]
    partial = [connect(base_url) for _ in range(SOCKETS)]
    for sock in partial:
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: ")
    assert httpx.get(f"{base_url}/healthz", timeout=5).status_code == 200  # served meanwhile
    for sock in idle + partial:
        assert closed_within(sock, HEADER_TIMEOUT_S + 5) == b""
        sock.close()
    assert time.monotonic() - began < HEADER_TIMEOUT_S + 6


def test_headers_sent_a_byte_at_a_time_are_cut_off_at_the_deadline(base_url: str) -> None:
    sock = connect(base_url)
    began = time.monotonic()
    request = b"GET /healthz HTTP/1.1\r\nHost: x\r\n" + b"X-Pad: " + b"a" * 200 + b"\r\n\r\n"
    try:
        for byte in request:
            sock.sendall(bytes([byte]))
            time.sleep(0.05)
    except (BrokenPipeError, ConnectionResetError):
        pass
    assert closed_within(sock, 5) == b""
    assert time.monotonic() - began < HEADER_TIMEOUT_S + 2
    sock.close()


def test_a_trickling_or_stalled_body_is_408_and_closed(base_url: str) -> None:
    head = (
        b"POST /v1/buildings/1/route HTTP/1.1\r\nHost: x\r\nX-API-Key: k\r\n"
        b"Content-Type: application/json\r\nContent-Length: 100000\r\n\r\n"
    )
    stalled = connect(base_url)
    stalled.sendall(head + b'{"from": ')
    trickle = connect(base_url)
    trickle.sendall(head)
    began = time.monotonic()
    answer = b""
    trickle.settimeout(0.2)
    while time.monotonic() - began < GRACE_S + 10:
        try:
            trickle.sendall(b" ")
            chunk = trickle.recv(65536)
            if not chunk:
                break
            answer += chunk
        except TimeoutError:
            continue
        except (BrokenPipeError, ConnectionResetError):
            break
    # the body is read before the key is checked: the deadline answers, not the (made-up) key
    assert answer.startswith(b"HTTP/1.1 408") and b"too slow" in answer, answer[:200]
    assert time.monotonic() - began < GRACE_S + 5
    assert closed_within(stalled, BODY_IDLE_S + 5).startswith(b"HTTP/1.1 408")
    trickle.close()
    stalled.close()


def test_an_idle_keep_alive_connection_is_closed(base_url: str) -> None:
    sock = connect(base_url)
    sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
    assert closed_within(sock, 5).startswith(b"HTTP/1.1 200")
    sock.close()
