"""foamlab in the browser: ``python app.py [--preset PATH] [--host HOST] [--port PORT] [--allow-origin O]``.

Serves on 127.0.0.1:8080 unless told otherwise and loads ``presets/slide.json``. Ctrl-C stops it.
"""

import argparse
import sys
import urllib.parse


def port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number from 0 to 65535, got {text!r}")
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be a whole number from 0 to 65535, got {value}")
    return value


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="app.py", description="Simulate and render liquid "
                                     "foam in the browser (Kück, Vogelgsang, Greiner 2002).")
    parser.add_argument("--preset", metavar="PATH", help="scene preset (default: presets/slide.json)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to listen on (default 127.0.0.1: this computer only)")
    parser.add_argument("--port", type=port, default=8080,
                        help="port (default 8080; the next free one when busy, 0 for any)")
    parser.add_argument("--allow-origin", metavar="ORIGIN", action="append", default=[],
                        help="also let pages from ORIGIN (scheme://host[:port]) drive the lab; "
                             "repeatable (default: only the lab's own page)")
    args = parser.parse_args(argv)  # bad flags: usage and exit status 2
    for origin in args.allow_origin:
        u = urllib.parse.urlsplit(origin)
        if u.scheme not in ("http", "https") or not u.netloc or u.path not in ("", "/"):
            parser.error(f"argument --allow-origin: must be scheme://host[:port] (http or https), "
                         f"got {origin!r}")

    from foamlab.viewer import serve

    return serve(args.preset, host=args.host, port=args.port, allow_origins=args.allow_origin)


if __name__ == "__main__":
    sys.exit(main())
