"""``python -m bench.readers URL TOKEN``: the API readers of :func:`bench.server.api_load`
(50 concurrent clients for 10 s) in a process of their own, and their figures printed.

The e-stop figures under load (:mod:`bench.trust`) take their readers from here: readers
that shared the e-stop client's event loop would put their own client-side work (50 HTTP
clients' parsing) into every e-stop's measured time, which a console in another browser
does not have.
"""

from __future__ import annotations

import asyncio
import sys
import time

from bench.server import api_load, report_api


def main() -> None:
    url, token = sys.argv[1], sys.argv[2]
    t0 = time.perf_counter()
    lat = asyncio.run(api_load(url, token))
    print("  readers (their own process): ", end="")
    report_api(lat, time.perf_counter() - t0)


if __name__ == "__main__":
    main()
