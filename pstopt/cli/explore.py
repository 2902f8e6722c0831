"""``pstopt explore``: the interactive report of a results folder served locally, with a
what-if panel.

    pstopt explore RESULTS [--port N] [--host 127.0.0.1] [--workspace DIR] [--write-results]

Serves the page ``pstopt report`` writes as ``explore.html`` (the same page, built by
:func:`pstopt.reports.interactive.render_page`) and three JSON endpoints: ``POST /api/score``
re-sizes and re-scores a changed design on the study's cycles
(:func:`pstopt.reports.interactive.whatif`, through ``simulate_designs`` as ``pstopt simulate``
does), ``POST /api/dynamic`` re-runs a design through the dynamic model on them
(:func:`pstopt.reports.interactive.dynamic_verdict`, as ``pstopt simulate --model dynamic``),
``POST /api/save`` writes it as a design file (``{"design": ..., "path": "NAME.toml"}``:
into ``DIR/designs/`` with ``--workspace``, else the path as given, relative to the current
folder; never into RESULTS unless ``--write-results``). Binds 127.0.0.1 by default (port 0: a
free one), prints its address and opens no browser. Standard library only (``http.server``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path

#: Default port of the explorer (*assumed*: a free one on most machines; 0 picks any free one).
DEFAULT_PORT = 8765
#: Largest request body read. [bytes] (*assumed*: a design is well under 1 kB)
MAX_BODY = 1 << 20


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "explore",
        help="serve a study's interactive report with a what-if panel (localhost)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("results", metavar="RESULTS", help="results folder of a study")
    parser.add_argument(
        "--port",
        type=int,
        default=DEFAULT_PORT,
        help=f"port (default {DEFAULT_PORT}; 0: any free port)",
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument(
        "--workspace", metavar="DIR", help="user workspace: saved designs go to DIR/designs/"
    )
    parser.add_argument(
        "--write-results", action="store_true", help="allow saving design files inside RESULTS"
    )
    parser.set_defaults(handler=run)


def _clean(value):
    """``value`` with NaN and infinities as None (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def save_target(path_text: str, results: Path, workspace: str | None, allow_results: bool) -> Path:
    """Where ``/api/save`` writes: ``workspace/designs/NAME.toml`` or the path as given; an
    :class:`InputError` for an empty name, a non-TOML name or a path inside RESULTS."""
    from pstopt.errors import InputError, Problem

    if not path_text or not path_text.strip():
        raise InputError(Problem("save", None, "path", "name the design file (NAME.toml)"))
    path = Path(path_text.strip())
    if path.suffix != ".toml":
        raise InputError(Problem("save", None, "path", "a design file ends in .toml", path_text))
    if workspace and not path.is_absolute():
        path = Path(workspace) / "designs" / path
    path = path.resolve()
    if not allow_results and path.is_relative_to(results.resolve()):
        raise InputError(
            Problem(
                "save",
                None,
                "path",
                "inside the results folder (start pstopt explore with --write-results to allow it)",
                str(path),
            )
        )
    return path


def make_handler(ctx, page: str, args):
    """The request handler class bound to one study context and its rendered page."""
    from pstopt.errors import InputError
    from pstopt.reports.interactive import dynamic_verdict, save_design, whatif

    body = page.encode("utf-8")

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, fmt, *a):  # one line per request on stderr
            sys.stderr.write("explore: " + fmt % a + "\n")

        def _send(self, code: int, data: bytes, kind: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(data)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(data)

        def _json(self, code: int, obj) -> None:
            self._send(code, json.dumps(_clean(obj), allow_nan=False).encode(), "application/json")

        def do_GET(self):
            if self.path in ("/", "/index.html", "/explore.html"):
                self._send(200, body, "text/html; charset=utf-8")
            else:
                self._json(404, {"error": f"no such page {self.path}"})

        def do_POST(self):
            length = int(self.headers.get("Content-Length") or 0)
            try:
                if length > MAX_BODY:
                    raise ValueError("request too large")
                request = json.loads(self.rfile.read(length) or b"{}")
                if self.path == "/api/score":
                    return self._json(200, whatif(ctx, request))
                if self.path == "/api/dynamic":
                    return self._json(200, dynamic_verdict(ctx, request))
                if self.path == "/api/save":
                    target = save_target(
                        str(request.get("path", "")), ctx.folder, args.workspace, args.write_results
                    )
                    return self._json(
                        200, {"path": str(save_design(ctx, request["design"], target))}
                    )
                return self._json(404, {"error": f"no such endpoint {self.path}"})
            except InputError as exc:
                return self._json(400, {"error": "; ".join(str(p) for p in exc.problems)})
            except (ValueError, KeyError, TypeError) as exc:
                return self._json(400, {"error": f"bad request: {exc}"})

    return Handler


def run(args) -> int:
    from pstopt.reports.interactive import build_payload, load_context, render_page

    ctx = load_context(args.results)
    page = render_page(build_payload(ctx=ctx), live=True)
    server = HTTPServer((args.host, args.port), make_handler(ctx, page, args))
    host, port = server.server_address[:2]
    print(
        f"pstopt explore: serving {ctx.spec.name} at http://{host}:{port}/ (Ctrl-C stops)",
        flush=True,
    )
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0
