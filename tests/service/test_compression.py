"""backend.compression: gzip for the large JSON answers only when the client accepts it, same JSON."""

from __future__ import annotations

import gzip
import json

import pytest
from starlette.requests import Request

from backend.compression import MIN_BYTES, accepts_gzip, json_response


def request(accept: str | None) -> Request:
    headers = [] if accept is None else [(b"accept-encoding", accept.encode())]
    return Request({"type": "http", "method": "GET", "path": "/", "headers": headers})


@pytest.mark.parametrize(("accept", "ok"), [
    (None, False), ("", False), ("identity", False), ("gzip", True), ("GZIP", True), ("br, gzip;q=0.5", True),
    ("gzip;q=0", False), ("gzip;q=0.0, br", False), ("*", True), ("deflate, br, zstd", False),
    ("gzip;q=bad", False), ("gzip, deflate, br, zstd", True),  # the last: what Chromium sends
])
def test_accept_encoding_is_read_as_http_says(accept: str | None, ok: bool) -> None:
    assert accepts_gzip(request(accept)) is ok


def test_a_large_answer_is_gzipped_for_a_client_that_accepts_it_and_decodes_to_the_same_json() -> None:
    body = json.dumps({"x": [i * 1e-7 for i in range(5000)]})
    zipped = json_response(request("gzip, deflate"), body)
    assert zipped.headers["content-encoding"] == "gzip" and zipped.headers["vary"] == "Accept-Encoding"
    assert len(zipped.body) < len(body) / 2  # positions as text compress well (4x at 80,000 particles)
    assert gzip.decompress(zipped.body).decode() == body
    plain = json_response(request(None), body)
    assert "content-encoding" not in plain.headers and plain.body.decode() == body
    assert plain.headers["vary"] == "Accept-Encoding" and plain.media_type == "application/json"


def test_a_small_answer_is_sent_as_it_is() -> None:
    small = json.dumps({"n": 1}).encode()
    assert len(small) < MIN_BYTES
    r = json_response(request("gzip"), small)
    assert "content-encoding" not in r.headers and r.body == small
