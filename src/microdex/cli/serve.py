"""`microdex serve`: start the web dashboard (FastAPI + uvicorn)."""

from __future__ import annotations

import re
import socket
import sys
from typing import Annotated

import typer

from microdex.errors import InputError


def access(host: str, token: str) -> str | None:
    """The token the server will demand: the given one, a new one on any address but
    127.0.0.1 / ::1 / localhost (127.0.0.2 too), else None."""
    from microdex.web.security import is_loopback, new_token

    if token:
        return token
    return None if is_loopback(host) else new_token()


def serve(
    host: Annotated[str, typer.Option(
        help="Address to bind; anything but 127.0.0.1 / ::1 requires a token.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port.")] = 8000,
    token: Annotated[str, typer.Option(
        help="Access token every request must carry (generated off loopback).")] = "",
) -> None:
    """Serve the operator interface: scene, design, plan, simulate, campaign, station."""
    import uvicorn

    from microdex.web.app import create_app

    check_address(host, port)
    check_token(token)
    sock = bound_socket(host, port)  # before the URL is shown: it must be ours
    tok = access(host, token)
    shown = f"[{host}]" if ":" in host else host
    if tok and not token:
        typer.echo(f"access token: {tok}")
    typer.echo(f"microdex serving on http://{shown}:{sock.getsockname()[1]}/"
               + (f"?token={tok}" if tok else ""))
    sys.stdout.flush()  # the operator (or a script reading the pipe) needs the URL now
    config = uvicorn.Config(create_app(token=tok), log_level="warning")
    uvicorn.Server(config).run(sockets=[sock])


URL_SAFE = re.compile(r"[A-Za-z0-9._~-]+")
"""The characters a token may hold: those a URL's query carries as they are (the
generated tokens are of these)."""


MIN_TOKEN, MAX_TOKEN = 16, 256
"""The shortest `--token`: 16 of the 66 URL-safe characters are 96 bits when drawn at
random, beyond guessing over the network (the generated tokens have 32, 192 bits); the
longest: it travels in every request, whose headers the server bounds (h11: 16 KiB)."""


def check_token(token: str) -> None:
    """Refuse a `--token` that the printed URL (`?token=`) or a header cannot carry as
    it is (`a&b` reached the server as `a`, a newline broke the printed line), or that is
    too short to be a secret (`MIN_TOKEN`: `--token x` let in whoever tried one letter)."""
    if token and not URL_SAFE.fullmatch(token):
        raise InputError("--token", token, "must hold only letters, digits and - . _ ~ "
                                           "(it travels in the URL and a header as it is)")
    if token and len(token) < MIN_TOKEN:
        raise InputError("--token", token, f"must be at least {MIN_TOKEN} characters: a "
                         "shorter one can be guessed (leave --token out for a random one "
                         "of 32)")
    if len(token) > MAX_TOKEN:
        raise InputError("--token", token, f"must be at most {MAX_TOKEN} characters (it "
                                           "travels in every request's URL or header)")


def check_address(host: str, port: int) -> None:
    """Refuse, before the server starts, a port out of range or a host that does not
    resolve (the socket's bind raised an OverflowError; uvicorn logged and exited 3)."""
    if not 0 <= port <= 65535:
        raise InputError("--port", port, "must be within 0..65535")
    try:
        socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (OSError, UnicodeError) as e:
        why = getattr(e, "strerror", None) or str(e)
        raise InputError("--host", host, f"cannot be resolved ({why})") from None


def bound_socket(host: str, port: int) -> socket.socket:
    """A TCP socket bound to (host, port) and listening, for the server (a client that
    connects before it runs waits in the backlog); a port in use or not ours to bind is a
    one-line InputError (uvicorn printed the URL first, then its own ERROR, exit 3)."""
    family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds
    try:
        sock.bind(address)
    except OSError as e:
        sock.close()
        raise InputError("--port", port, f"cannot be bound on {host} ({e.strerror})") from None
    sock.listen(2048)  # uvicorn's backlog
    return sock
