"""gzip for the large JSON answers (the particle states of the deformed-cell view, the plot figures).

Not Starlette's GZipMiddleware over the whole app: it would also compress the answers that carry a
secret next to text a request chooses (a new user's token, error messages that echo input), which
is what the BREACH attack reads through the compressed length. These answers hold result numbers
only. The JSON is unchanged: a client that sends no `Accept-Encoding: gzip` gets it as before, and
every HTTP client (browsers, httpx, requests, curl --compressed) decodes it transparently.

Measured on the 80,000-particle state of tests/frontend/test_cell_viewer.py (see LEVEL).
"""

from __future__ import annotations

import gzip

from fastapi import Request, Response

#: Below this many bytes the header and the CPU cost more than the bytes saved.
MIN_BYTES = 1024
#: zlib level 5. Measured on the 80,000-particle state (3,576,988 bytes of JSON): level 1 gives
#: 1,090,172 bytes in 33 ms, 5 gives 896,431 (4.0x smaller) in 105 ms, 9 gives 825,330 in 1.9 s; the
#: answer is made on every request (never cached), and making the JSON itself takes about 220 ms.
LEVEL = 5


def accepts_gzip(request: Request) -> bool:
    """Whether the request's Accept-Encoding allows gzip (`gzip`, `gzip;q=0.5`, `*`; not `gzip;q=0`)."""
    for part in request.headers.get("accept-encoding", "").split(","):
        name, _, params = part.strip().partition(";")
        if name.strip().lower() not in ("gzip", "*"):
            continue
        q = params.strip().lower()
        if q.startswith("q="):
            try:
                return float(q[2:]) > 0
            except ValueError:
                return False
        return True
    return False


def json_response(request: Request, body: bytes | str) -> Response:
    """`body` (JSON text) as the answer, gzip-compressed when the client accepts it and it is large."""
    data = body.encode() if isinstance(body, str) else body
    headers = {"Vary": "Accept-Encoding"}
    if len(data) >= MIN_BYTES and accepts_gzip(request):
        data = gzip.compress(data, compresslevel=LEVEL, mtime=0)
        headers["Content-Encoding"] = "gzip"
    return Response(data, media_type="application/json", headers=headers)
