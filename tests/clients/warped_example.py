"""``python warped_example.py WARP URL GRPC_PORT example.py``: runs a MAVSDK-Python example file unmodified, as
``python example.py`` runs it, with two differences a user meets by editing the example for their setup:

- its ``asyncio.sleep`` delays divided by WARP, so a vehicle paced WARP times faster flies the same flight in vehicle
  time (an example's ``sleep(4)`` is its climb's length) in 1/WARP of the wall time;
- its vehicle: ``System()`` starts its ``mavsdk_server`` on gRPC ``GRPC_PORT`` instead of 50051, and
  ``System.connect()`` connects to ``URL`` instead of the address the example names (PX4's ``udpin://0.0.0.0:14540``,
  instance 0's): the suite's vehicle is any free instance, and a user's own MAVSDK or instance 0 may run meanwhile.

Nothing else of the example, of MAVSDK or of its ``mavsdk_server`` changes."""

from __future__ import annotations

import asyncio
import runpy
import sys
import warnings


def main() -> None:
    if len(sys.argv) != 5:
        raise SystemExit("usage: warped_example.py WARP URL GRPC_PORT example.py")
    warp, url, port, path = float(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4]
    if not warp > 0.0:
        raise SystemExit(f"warped_example: WARP must be > 0, got {sys.argv[1]}")
    sleep = asyncio.sleep

    async def warped(delay: float, result=None):
        return await sleep(delay / warp, result)

    asyncio.sleep = warped  # type: ignore[assignment]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # mavsdk 3.x: the wrapper continues as 'mavsdk-grpc'
        from mavsdk import System
    init, connect = System.__init__, System.connect

    def on_port(self, mavsdk_server_address=None, _port=None, *args, **kwargs):
        kwargs.pop("port", None)
        init(self, mavsdk_server_address, port, *args, **kwargs)

    async def to_url(self, system_address=None):
        return await connect(self, system_address=url)

    System.__init__ = on_port  # type: ignore[method-assign]
    System.connect = to_url  # type: ignore[method-assign]
    sys.argv = [path]
    runpy.run_path(path, run_name="__main__")


if __name__ == "__main__":
    main()
