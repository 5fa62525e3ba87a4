"""``cache info`` and ``cache clear``: what the cache directory holds, and emptying it."""

from __future__ import annotations

import typer
from rich.markup import escape

from ._common import JsonOpt, Table, _command, _emit, app, err, out

cache_app = typer.Typer(
    help="The cache directory ($TRUSTUAV_CACHE_DIR): what it holds, and clearing it.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(cache_app, name="cache")


def _bytes(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return str(n)  # pragma: no cover


@cache_app.command("info")
@_command
def info(json_out: JsonOpt = False) -> None:
    """List what the cache holds: exported kernels, JAX's compiled programs, reproduce's results."""
    from ..engine._cache import info as cache_info

    r = cache_info()
    if json_out:
        _emit(r)
        return
    if not r["enabled"]:
        err.print("the cache is off (TRUSTUAV_CACHE_DIR)", highlight=False)
    t = Table(title=escape(f"cache {r['dir'] or '(off)'}"))
    for c in ("section", "files", "size", "what"):
        t.add_column(c, justify="right" if c in ("files", "size") else "left", overflow="fold")
    for name, s in r["sections"].items():
        t.add_row(name, str(s["files"]), _bytes(s["bytes"]), escape(s["description"]))
    t.add_row("total", str(r["files"]), _bytes(r["bytes"]), "")
    out.print(t)
    kernels = r["sections"]["aot"].get("kernels") or {}
    if kernels:
        listed = ", ".join(f"{k} ({n})" for k, n in kernels.items())
        out.print(escape(f"kernels: {listed}"), highlight=False, soft_wrap=True)
    listed = ", ".join(f"{k} {v}" for k, v in r["versions"].items())
    out.print(escape(f"keys hold: {listed} and the source of the code"), highlight=False, soft_wrap=True)


@cache_app.command("clear")
@_command
def clear(json_out: JsonOpt = False) -> None:
    """Remove every entry of the cache; the next run traces and compiles again."""
    from ..engine._cache import clear as cache_clear

    r = cache_clear()
    if json_out:
        _emit(r)
        return
    where = r["dir"] or "the temporary directory (the cache is off)"
    out.print(escape(f"removed {r['files']} files ({_bytes(r['bytes'])}) from {where}"), highlight=False)
