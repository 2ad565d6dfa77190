"""``vtol-gcs param list|get|set|save|load``: the vehicle's parameters over the MAVLink parameter protocol.

Writes (``set``, ``load``) are refused while the vehicle is in the air (landed state TAKEOFF, IN_AIR or LANDING,
or armed with no landed state reported) unless ``--force``: a gain changed mid-flight changes how it flies.
``save`` writes a local file, one ``NAME VALUE`` per line (MAVProxy's ``.parm`` format, ``#`` comments);
``load`` reads that format (or ``NAME,VALUE``) and sets only the values that differ, checking each echo.
"""

from __future__ import annotations

import fnmatch
import math
import struct
import sys
from pathlib import Path

from .. import cli_support
from ..cli_support import Context, GcsError, Result, UsageError
from ..client import VehicleClient, VehicleError

NAME = "param"
HELP = "list, get, set, save or load the vehicle's parameters (writes refused in the air unless --force)"


def add_arguments(ap) -> None:
    sub = ap.add_subparsers(dest="action", required=True, metavar="ACTION")

    def action(name, help_text):
        p = sub.add_parser(name, help=help_text, description=help_text)
        return p

    p = action("list", "print every parameter (or those matching PATTERN, e.g. 'ALT_*')")
    p.add_argument("pattern", nargs="?", default="*", help="shell-style name pattern, case-insensitive (default *)")
    p = action("get", "print the named parameters")
    p.add_argument("names", nargs="+", metavar="NAME")
    p = action("set", "set one parameter and check the vehicle's echo")
    p.add_argument("name", metavar="NAME")
    p.add_argument("value", type=cli_support.finite_float, metavar="VALUE")
    p.add_argument("--force", action="store_true", help="write even while the vehicle is in the air")
    p = action("save", "save the parameters (or those matching PATTERN) to a local file")
    p.add_argument("file", type=Path, metavar="FILE")
    p.add_argument("pattern", nargs="?", default="*", help="shell-style name pattern (default *)")
    p = action("load", "set the parameters listed in a local file (NAME VALUE per line)")
    p.add_argument("file", type=Path, metavar="FILE")
    p.add_argument("--force", action="store_true", help="write even while the vehicle is in the air")
    for p in sub.choices.values():
        cli_support.add_vehicle_options(p, timeout_s=30.0)
        cli_support.add_json_option(p)


def real32(value: float) -> float:
    """The value as the wire carries it (all parameters are REAL32)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def fmt_value(value: float) -> str:
    """Nine significant digits: a REAL32 written this way reads back to the same REAL32."""
    return f"{value:.9g}"


def _refuse_in_air(c: VehicleClient, ctx: Context) -> None:
    if getattr(ctx.args, "force", False):
        return
    if c.in_the_air():
        s = c.state
        where = f"{s.landed}, altitude {s.alt_m:.1f} m" if math.isfinite(s.alt_m) else s.landed
        raise GcsError(
            f"refusing to write parameters while the vehicle is in the air ({where}): land first, or use --force",
            in_air=True,
        )


def read_param_file(path: Path) -> dict[str, float]:
    values: dict[str, float] = {}
    for n, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) < 2:
            raise UsageError(f"{path}:{n}: expected NAME VALUE, got {raw.strip()!r}")
        try:
            value = float(parts[1])
        except ValueError:
            raise UsageError(f"{path}:{n}: {parts[1]!r} is not a number") from None
        if not math.isfinite(value):
            raise UsageError(f"{path}:{n}: {parts[0]} = {parts[1]} is not finite")
        values[parts[0].upper()] = value
    return values


def _matching(params: dict[str, float], pattern: str) -> dict[str, float]:
    pat = pattern.upper()
    return {k: v for k, v in params.items() if fnmatch.fnmatchcase(k.upper(), pat)}


def _table(params: dict[str, float]) -> str:
    width = max((len(k) for k in params), default=0)
    return "\n".join(f"{k:<{width}}  {fmt_value(v)}" for k, v in params.items())


def _one_s(ctx: Context) -> float:
    """The timeout of one parameter's exchange: 3 s at most, what is left of --timeout, 0.1 s at least."""
    return max(min(ctx.deadline.left(), 3.0), 0.1)


def _list(ctx: Context, c) -> Result:
    params = _matching(c.param_list(timeout_s=ctx.deadline.left()), ctx.args.pattern)
    return Result({"action": "list", "count": len(params), "params": params}, _table(params) or "no parameter matches")


def _get(ctx: Context, c) -> Result:
    params = {}
    for name in ctx.args.names:
        params[name.upper()] = c.param_get(name, timeout_s=_one_s(ctx))
    return Result({"action": "get", "params": params}, _table(params))


def _set(ctx: Context, c) -> Result:
    a = ctx.args
    name = a.name.upper()
    old = c.param_get(name, timeout_s=_one_s(ctx))
    _refuse_in_air(c, ctx)
    value = c.param_set(name, a.value, timeout_s=_one_s(ctx))
    return Result(
        {"action": "set", "name": name, "old": old, "value": value, "forced": a.force},
        f"{name} = {fmt_value(value)} (was {fmt_value(old)})",
    )


def _save(ctx: Context, c) -> Result:
    a = ctx.args
    params = _matching(c.param_list(timeout_s=ctx.deadline.left()), a.pattern)
    if not params:
        raise GcsError(f"no parameter matches {a.pattern!r}: nothing saved")
    a.file.parent.mkdir(parents=True, exist_ok=True)
    header = f"# vtol-gcs param save: sysid {c.sysid}, {len(params)} parameters, vehicle time {c.state.time_s:.1f} s\n"
    a.file.write_text(header + "".join(f"{k} {fmt_value(v)}\n" for k, v in sorted(params.items())))
    return Result(
        {"action": "save", "file": str(a.file), "count": len(params)}, f"saved {len(params)} parameters to {a.file}"
    )


def _load(ctx: Context, c) -> Result:
    a = ctx.args
    wanted = read_param_file(a.file)
    if not wanted:
        raise UsageError(f"{a.file}: no parameters in the file")
    _refuse_in_air(c, ctx)
    current = c.param_list(timeout_s=ctx.deadline.left())
    changed, failed, unchanged = {}, {}, 0
    for name, value in wanted.items():
        if name not in current:
            failed[name] = "unknown parameter"
            continue
        if real32(value) == real32(current[name]):
            unchanged += 1
            continue
        try:
            got = c.param_set(name, value, timeout_s=_one_s(ctx))
            changed[name] = {"old": current[name], "new": got}
        except VehicleError as exc:
            failed[name] = str(exc)
    data = {"action": "load", "file": str(a.file), "changed": changed, "unchanged": unchanged, "failed": failed}
    lines = [f"{k}: {fmt_value(v['old'])} -> {fmt_value(v['new'])}" for k, v in changed.items()]
    lines.append(f"loaded {a.file}: {len(changed)} changed, {unchanged} unchanged, {len(failed)} failed")
    if failed:
        error = "not loaded: " + "; ".join(f"{k}: {v}" for k, v in failed.items())
        return Result(data, "\n".join(lines), ok=False, error=error)
    return Result(data, "\n".join(lines))


ACTIONS = {"list": _list, "get": _get, "set": _set, "save": _save, "load": _load}


def run(ctx: Context) -> Result:
    c = ctx.vehicle()
    action = ACTIONS.get(ctx.args.action)
    if action is None:
        raise UsageError(f"unknown action {ctx.args.action!r}")
    return action(ctx, c)


def main(argv=None) -> int:
    return cli_support.main(sys.modules[__name__], argv)


if __name__ == "__main__":
    sys.exit(main())
