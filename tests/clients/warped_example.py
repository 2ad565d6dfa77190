"""``python warped_example.py WARP example.py``: runs a MAVSDK-Python example file unmodified, as ``python
example.py`` runs it, with its ``asyncio.sleep`` delays divided by WARP, so a vehicle paced WARP times faster
flies the same flight in vehicle time (an example's ``sleep(4)`` is its climb's length) in 1/WARP of the wall time.
Nothing else of the example, of MAVSDK or of its ``mavsdk_server`` changes."""

from __future__ import annotations

import asyncio
import runpy
import sys


def main() -> None:
    warp, path = float(sys.argv[1]), sys.argv[2]
    if not warp > 0.0:
        raise SystemExit(f"warped_example: WARP must be > 0, got {sys.argv[1]}")
    sleep = asyncio.sleep

    async def warped(delay: float, result=None):
        return await sleep(delay / warp, result)

    asyncio.sleep = warped  # type: ignore[assignment]
    sys.argv = [path]
    runpy.run_path(path, run_name="__main__")


if __name__ == "__main__":
    main()
