"""Whether a Ray cluster answers at ``--address``, found out within seconds.

``ray.init(address=...)`` retries an address where nothing listens for minutes, and ends an
``"auto"`` that finds no cluster in a traceback; :func:`ray_address_problem` asks first: ``"auto"``
(or an empty ``RAY_ADDRESS``) must find a running cluster the way Ray does, and a ``host:port``
(or ``ray://host:port``) must accept a TCP connection within :data:`CONNECT_TIMEOUT`.
"""

from __future__ import annotations

import socket

CONNECT_TIMEOUT = 5.0  # [s]
START_HINT = (
    "start one with `ray start --head` (then --address auto, or the address it prints), "
    "or leave out --address for a Ray of this process"
)


def _auto_address() -> str | None:
    """The address Ray's ``"auto"`` resolves to, or None if it finds no running cluster."""
    from ray._private import services

    try:
        return services.canonicalize_bootstrap_address_or_die("auto")
    except ConnectionError:
        return None


def _host_port(address: str) -> tuple[str, int] | None:
    host, colon, port = address.removeprefix("ray://").rpartition(":")
    if not colon or not host or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def ray_address_problem(address: str, timeout: float = CONNECT_TIMEOUT) -> str | None:
    """What is wrong with ``--address`` (a message that says how to start a cluster), or None."""
    if address == "auto":
        found = _auto_address()
        if found is None:
            return f"--address auto: no Ray cluster is running on this machine; {START_HINT}"
        address = found
    host_port = _host_port(address)
    if host_port is None:
        return f"--address: expected auto, HOST:PORT or ray://HOST:PORT, got {address!r}"
    try:
        with socket.create_connection(host_port, timeout=timeout):
            return None
    except OSError as error:
        reason = "no answer" if isinstance(error, TimeoutError) else error.strerror or str(error)
        return (
            f"--address {address}: no Ray cluster answers there ({reason} within {timeout:g} s); {START_HINT}"
        )
