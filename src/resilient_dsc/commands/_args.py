"""Argument types shared by the commands (argparse ``type=`` callables)."""

from __future__ import annotations

import argparse


def positive(text: str) -> float:
    """A finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0 < v < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return v


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


SCHEMES = ("tcp://", "tls://", "inproc://", "ucx://")


def add_cluster_arguments(p: argparse.ArgumentParser) -> None:
    """``--scheduler``, ``--workers``, ``--dashboard`` and the TLS flags of many-run commands."""
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="existing dask.distributed scheduler, e.g. tcp://127.0.0.1:8786 or "
        "tls://HOST:PORT (default: a LocalCluster on this machine)",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=2,
        help="LocalCluster worker processes, 1 thread each (default 2)",
    )
    p.add_argument(
        "--dashboard",
        action="store_true",
        help="start the LocalCluster's Dask dashboard on 127.0.0.1 (URL on stderr; default off)",
    )
    tls = p.add_argument_group(
        "TLS (for --scheduler tls://HOST:PORT; default: Dask's distributed.comm.tls config)"
    )
    tls.add_argument("--tls-ca-file", metavar="PEM", help="CA certificate of the cluster")
    tls.add_argument("--tls-cert", metavar="PEM", help="this client's certificate")
    tls.add_argument("--tls-key", metavar="PEM", help="this client's private key")


def cluster_options(args: argparse.Namespace) -> dict:
    """Checked ``scheduler``, ``security`` and ``dashboard`` of :func:`add_cluster_arguments`."""
    from ..errors import InputError
    from ..sweeps.execute import tls_security

    if args.scheduler is not None and not args.scheduler.startswith(SCHEMES):
        raise InputError(
            f"--scheduler: expected an address like tcp://host:port, got {args.scheduler!r}"
        )
    security = tls_security(args.tls_ca_file, args.tls_cert, args.tls_key)
    if security is not None and not (args.scheduler or "").startswith("tls://"):
        raise InputError("--tls-ca-file: the TLS flags need --scheduler tls://HOST:PORT")
    if args.dashboard and args.scheduler is not None:
        raise InputError("--dashboard: only for the LocalCluster (no --scheduler)")
    return {"scheduler": args.scheduler, "security": security, "dashboard": args.dashboard}


def runner_options(args: argparse.Namespace) -> dict:
    """``workers``, ``scheduler``, ``security``, ``dashboard`` of a command with
    :func:`add_cluster_arguments` and ``--in-process`` (no Dask: ``workers=None``)."""
    from ..errors import InputError

    cluster = cluster_options(args)
    if args.in_process and (args.scheduler is not None or args.dashboard):
        raise InputError("--in-process: cannot be combined with --scheduler or --dashboard")
    return {"workers": None if args.in_process or args.scheduler else args.workers, **cluster}
