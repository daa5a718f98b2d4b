"""``torcreep explore``: the local web app (argument handling only)."""

from __future__ import annotations

__all__ = ["add_explore_parser"]


def add_explore_parser(sub) -> None:
    p = sub.add_parser("explore", help="a local web app to explore the model",
                       description="Start the torcreep explorer on 127.0.0.1 and open it in the "
                                   "browser.")
    p.add_argument("--port", type=int, default=None, help="port (default: a free one)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.set_defaults(func=_cmd)



def _cmd(args) -> int:
    import webbrowser

    from torcreep.viz.explore import HOST, serve

    srv = serve(args.port, block=False)
    url = f"http://{HOST}:{srv.port}/"
    print(f"torcreep explorer at {url} (Ctrl-C to stop)", flush=True)
    if not args.no_browser:
        webbrowser.open(url)
    try:
        srv.join()
    except KeyboardInterrupt:  # pragma: no cover
        srv.stop()
    return 0
