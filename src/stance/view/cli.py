"""``stance view RUN_DIR [RUN_DIR ...] [--port P | --html FILE]``: runs in 3-D in the browser.

Without ``--html``: serves the runs on http://127.0.0.1:P/ (:mod:`stance.view.server`) and
opens the browser where there is a display; Ctrl-C stops it. With ``--html FILE``: writes
one self-contained page (:mod:`stance.view.page`) that plays offline, from a file, with no
server; an existing file is replaced only when stance view wrote it, or with
``--overwrite``. Two or more runs (e.g. ``runs/paper-paper runs/paper-paper-mujoco``) are
overlaid or side by side (``--layout``), a colour each.

Commands that write a run print the line that views it (:func:`view_command`):
``stance simulate`` does; ``stance walk`` (issue 13) is to print it too.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
import webbrowser
from pathlib import Path

from stance.errors import StanceError
from stance.view.frames import DEFAULT_RATE

LAYOUTS = ("overlay", "side")
MAX_RATE = 1000.0  # [Hz]


def view_command(run_dir: str | Path) -> str:
    """The command line that shows ``run_dir`` in 3-D."""
    return f"stance view {shlex.quote(str(run_dir))}"


def port_number(text: str) -> int:
    """A TCP port, 0 (any free one) to 65535."""
    try:
        p = int(text)
    except ValueError:
        p = -1
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"got {text!r}; valid: 0 (any free port) to 65535")
    return p


def play_rate(text: str) -> float:
    """Frames per second of simulated time, 1 to :data:`MAX_RATE`."""
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not (math.isfinite(x) and 1.0 <= x <= MAX_RATE):
        raise argparse.ArgumentTypeError(f"got {text!r}; valid: 1 to {MAX_RATE:g} [Hz]")
    return x


def _notes(rates: list[float], asked: float, notes: list[str], runs: list[str]) -> None:
    for run, rate in zip(runs, rates, strict=True):
        if rate < asked - 1e-9:
            print(
                f"stance view: note: {run} plays {rate:.4g} frames per simulated second "
                "(the log's own rate, or at most 6000 frames a run and 12000 a page)",
                file=sys.stderr,
            )
    for n in notes:
        print(f"stance view: note: {n}", file=sys.stderr)


def _write_html(args: argparse.Namespace) -> int:
    from stance.output_files import check_output_file, starts_with, write_text
    from stance.view.page import GENERATED
    from stance.view.runs import build_page

    recognise = starts_with(GENERATED)
    check_output_file(args.html, "--html", overwrite=args.overwrite, recognise=recognise)
    print(f"stance view: building the page of {len(args.runs)} run(s) ...", file=sys.stderr)
    page = build_page(args.runs, args.robot, args.rate, args.layout)
    _notes(page.rates, args.rate, page.notes, args.runs)
    write_text(args.html, page.html, "--html", overwrite=args.overwrite, recognise=recognise)
    size = len(page.html.encode("utf-8")) / 1e6
    print(f"wrote {args.html} ({size:.1f} MB, self-contained: open it in any browser)")
    return 0


def _serve(args: argparse.Namespace) -> int:
    from stance.view.runs import Page, build_page
    from stance.view.server import LiveView, bind, serve

    print(f"stance view: building the scene of {len(args.runs)} run(s) ...", file=sys.stderr)
    built: list[Page] = []

    def build(version: str) -> str:
        page = build_page(args.runs, args.robot, args.rate, args.layout, {"version": version})
        if not built:
            _notes(page.rates, args.rate, page.notes, args.runs)
        built.append(page)
        del built[:-1]
        return page.html

    view = LiveView([Path(d) for d in args.runs], build)
    server = bind(view, args.port)

    def ready(url: str) -> None:
        print(f"stance view: serving {len(args.runs)} run(s) at {url} (Ctrl-C to stop)", flush=True)
        if not args.no_browser and _has_display():
            webbrowser.open(url)
        elif not args.no_browser:
            print("stance view: no display here; open that address in a browser", flush=True)

    try:
        serve(server, ready)
    except KeyboardInterrupt:  # Ctrl-C is how a server stops: done, not failed
        print("stance view: stopped", file=sys.stderr)
    return 0


def _has_display() -> bool:
    """A graphical browser can open here (a terminal browser would take over the shell)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _view(args: argparse.Namespace) -> int:
    if args.overwrite and args.html is None:
        raise StanceError("--overwrite: valid only with --html FILE (a server writes nothing)")
    return _write_html(args) if args.html is not None else _serve(args)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="see runs in 3-D in the browser (live on 127.0.0.1, or one offline page)",
        description="Show run folders (stance simulate) in 3-D: the robot, floor, support "
        "polygon, ZMP, CoM, contact forces, torso reference and footprints, with play/pause, "
        "time and speed. Serves them on 127.0.0.1, or writes one self-contained page.",
    )
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="folders written by stance simulate")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--port",
        type=port_number,
        default=None,
        metavar="P",
        help="serve on http://127.0.0.1:P/ (default: 7000, or the next free port up to "
        "7019; 0: any free port)",
    )
    mode.add_argument(
        "--html",
        default=None,
        metavar="FILE",
        help="write one self-contained page that plays offline, instead of serving",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="--html: replace a file stance did not write"
    )
    p.add_argument(
        "--layout", choices=LAYOUTS, default="overlay", help="two or more runs: overlay or side"
    )
    p.add_argument(
        "--rate",
        type=play_rate,
        default=DEFAULT_RATE,
        metavar="HZ",
        help=f"frames per simulated second (default {DEFAULT_RATE:g}; at most the log's rate)",
    )
    p.add_argument(
        "--robot", default=None, help="robot file of the runs (default: the one each log names)"
    )
    p.add_argument("--no-browser", action="store_true", help="serve without opening a browser")
    p.set_defaults(func=_view)
