"""Clusters: every listening socket on loopback; a TLS scheduler works and refuses strangers."""

from __future__ import annotations

import datetime
import ipaddress
import os
import subprocess
import sys
from pathlib import Path

import pytest

from resilient_dsc.cli import main as cli_main
from resilient_dsc.sweeps import store
from resilient_dsc.sweeps.execute import local_cluster

pytest.importorskip("distributed")
psutil = pytest.importorskip("psutil")

LOOPBACK = {"127.0.0.1", "::1"}

TINY = """\
scenario = "example2"
controllers = ["proposed"]
horizon = 0.5
output_step = 0.05
stable_bound = 1.0
backend = "reference"
rtol = 1e-6
atol = 1e-8
[grid]
phi_amplitude = {values = [0.0, 0.5]}
phi_frequency = {values = [1.0]}
"""


def listening_sockets() -> list[tuple[int, str, str, int]]:
    """(pid, process name, ip, port) of every LISTEN socket of this process and its children."""
    me = psutil.Process()
    out = []
    for proc in [me, *me.children(recursive=True)]:
        try:
            conns = proc.net_connections(kind="inet")
            name = " ".join(proc.cmdline()[-2:]) if proc.pid != me.pid else "driver (this process)"
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        out.extend(
            (proc.pid, name, c.laddr.ip, c.laddr.port)
            for c in conns
            if c.status == psutil.CONN_LISTEN
        )
    return sorted(out)


@pytest.mark.parametrize("dashboard", [False, True])
def test_local_cluster_listens_on_loopback_only(dashboard, capsys):
    urls = []
    with local_cluster(2, dashboard=dashboard, on_dashboard=urls.append) as client:
        client.wait_for_workers(2, timeout=120)
        socks = listening_sockets()
        workers = client.run(os.getpid)
        role = {int(client.scheduler.address.rsplit(":", 1)[1]): "scheduler"}
        for addr, w in client.scheduler_info()["workers"].items():
            role[int(addr.rsplit(":", 1)[1])] = "worker"
            role[int(w["nanny"].rsplit(":", 1)[1])] = "nanny"
        for url in urls:
            role[int(url.split(":")[2].split("/")[0])] = "dashboard"
    with capsys.disabled():  # the socket list, for the record (pytest -s)
        print(f"\nlistening sockets of the local cluster (dashboard={dashboard}):")
        for pid, name, ip, port in socks:
            what = role.get(port, "HTTP server (health, metrics)")
            where = "driver process" if name.startswith("driver") else "worker process"
            print(f"  pid {pid:7d}  {ip}:{port:<6d} {what} in the {where}")
    assert socks, "no listening socket found: the check would prove nothing"
    assert {pid for pid, *_ in socks} >= set(workers.values())  # the workers were inspected
    bad = [s for s in socks if s[2] not in LOOPBACK]
    assert not bad, f"sockets beyond loopback: {bad}"
    if dashboard:
        (url,) = urls
        assert url.startswith("http://127.0.0.1:")
        port = int(url.split(":")[2].split("/")[0])
        assert port in {p for *_, p in socks}
    else:
        assert urls == []


def test_cli_dashboard_flag_prints_its_url(tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    rc = cli_main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-plots", "--dashboard"])
    err = capsys.readouterr().err
    assert rc == 0
    assert "sweep: Dask dashboard at http://127.0.0.1:" in err


# ----------------------------------------------------------------------------- TLS
def make_certificates(folder: Path, tag: str = "") -> dict[str, str]:
    """A CA, and a certificate + key for 127.0.0.1/localhost signed by it (PEM files)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.UTC)

    def name(cn):
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])

    def pem_key(key):
        return key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (
        x509.CertificateBuilder()
        .subject_name(name("resilient-dsc test CA"))
        .issuer_name(name("resilient-dsc test CA"))
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .sign(ca_key, hashes.SHA256())
    )
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (
        x509.CertificateBuilder()
        .subject_name(name("localhost"))
        .issuer_name(ca.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(
            x509.SubjectAlternativeName(
                [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
            ),
            critical=False,
        )
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .sign(ca_key, hashes.SHA256())
    )
    files = {
        "ca": folder / f"{tag}ca.pem",
        "cert": folder / f"{tag}cert.pem",
        "key": folder / f"{tag}key.pem",
    }
    files["ca"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    files["cert"].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    files["key"].write_bytes(pem_key(key))
    return {k: str(v) for k, v in files.items()}


@pytest.fixture(scope="module")
def tls_cluster(tmp_path_factory):
    from distributed.security import Security

    certs = make_certificates(tmp_path_factory.mktemp("certs"))
    server = Security(
        tls_ca_file=certs["ca"],
        tls_scheduler_cert=certs["cert"],
        tls_scheduler_key=certs["key"],
        tls_worker_cert=certs["cert"],
        tls_worker_key=certs["key"],
        tls_client_cert=certs["cert"],
        tls_client_key=certs["key"],
        require_encryption=True,
    )
    with local_cluster(1, security=server) as client:
        client.wait_for_workers(1, timeout=120)
        yield client.scheduler.address, certs


def connect_directly(address: str, security=None) -> None:
    """A plain dask client's connection attempt, run on this thread's own event loop.

    An asynchronous client starts no IO-loop thread, so the attempt cannot fail on the
    10 s start-up allowance of such a thread on a loaded machine.
    """
    import asyncio
    import gc

    from distributed import Client

    async def attempt() -> None:
        client = await Client(address, security=security, timeout="5s", asynchronous=True)
        await client.close()

    try:
        asyncio.run(attempt())
    finally:
        # a refused attempt leaves a half-made client: finalised now, not inside the next
        # client's start (whose loop-runner lock its __del__ would wait on forever)
        gc.collect()


def test_tls_scheduler_runs_a_sweep_with_the_flags_and_refuses_strangers(
    tmp_path, tls_cluster, capsys
):
    from distributed.security import Security

    address, certs = tls_cluster
    assert address.startswith("tls://127.0.0.1:")
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    flags = ["--tls-ca-file", certs["ca"], "--tls-cert", certs["cert"], "--tls-key", certs["key"]]
    base = ["sweep", str(spec), "--scheduler", address, "--no-plots", "--quiet"]
    assert cli_main([*base, "--out", str(tmp_path / "a"), *flags]) == 0
    assert "2 rows in" in capsys.readouterr().out
    assert len(store.read_results(tmp_path / "a")) == 2

    # no certificate at all: refused, one line, exit 2, nothing written
    assert cli_main([*base, "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "error: --scheduler: cannot reach a dask scheduler at 'tls://127.0.0.1:" in err
    assert "--tls-ca-file" in err and "Traceback" not in err
    assert store.read_results(tmp_path / "b") is None

    # a client that trusts the scheduler (right CA) but shows a certificate of another CA:
    # the scheduler refuses the handshake
    other = make_certificates(tmp_path, tag="stranger-")
    stranger = Security(
        tls_ca_file=certs["ca"],
        tls_client_cert=other["cert"],
        tls_client_key=other["key"],
        require_encryption=True,
    )
    with pytest.raises((OSError, TimeoutError)):
        connect_directly(address, security=stranger)
    # the same attempt with this cluster's own client certificate connects
    own = Security(
        tls_ca_file=certs["ca"],
        tls_client_cert=certs["cert"],
        tls_client_key=certs["key"],
        require_encryption=True,
    )
    connect_directly(address, security=own)
    flags_stranger = ["--tls-ca-file", certs["ca"], "--tls-cert", other["cert"]]
    flags_stranger += ["--tls-key", other["key"]]
    assert cli_main([*base, "--out", str(tmp_path / "s"), *flags_stranger]) == 2
    assert "cannot reach a dask scheduler" in capsys.readouterr().err
    # a plain tcp client: refused
    with pytest.raises((OSError, TimeoutError, ValueError)):
        connect_directly(address.replace("tls://", "tcp://"))
    # half the flags: a one-line input error before any connection
    assert cli_main([*base, "--out", str(tmp_path / "c"), *flags[:2]]) == 2
    assert "--tls-cert: missing" in capsys.readouterr().err


@pytest.mark.slow  # two CLI processes: ~35 s on the shared machine
def test_tls_scheduler_with_dask_configuration_from_the_environment(tmp_path, tls_cluster):
    """The CLI as a process, TLS from DASK_DISTRIBUTED__COMM__TLS__* variables alone."""
    address, certs = tls_cluster
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    env = dict(
        os.environ,
        DASK_DISTRIBUTED__COMM__TLS__CA_FILE=certs["ca"],
        DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT=certs["cert"],
        DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY=certs["key"],
        DASK_DISTRIBUTED__COMM__REQUIRE_ENCRYPTION="True",
    )
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "resilient_dsc", "sweep", str(spec), "--out", str(out)]
    cmd += ["--scheduler", address, "--no-plots", "--quiet"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "2 rows in" in proc.stdout
    # the same command without the variables is refused
    bare = {k: v for k, v in env.items() if not k.startswith("DASK_DISTRIBUTED__COMM")}
    cmd[cmd.index(str(out))] = str(tmp_path / "p")
    proc = subprocess.run(cmd, env=bare, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "cannot reach a dask scheduler" in proc.stderr


def test_a_refused_scheduler_leaves_no_client_to_a_later_collection():
    """A failed ``connect`` finalises its half-made client at once. Left as garbage, its
    ``__del__`` would run at some later collection, possibly inside another client's start,
    and wait there forever on the loop-runner lock that start holds (seen in a test run)."""
    import gc

    from distributed import Client

    from resilient_dsc.errors import InputError
    from resilient_dsc.sweeps.execute import connect

    gc.collect()
    gc.disable()  # only the collections the code under test makes
    try:
        with pytest.raises(InputError, match="cannot reach a dask scheduler"):
            with connect("tcp://127.0.0.1:9", timeout="1s"):
                pass
        gc.set_debug(gc.DEBUG_SAVEALL)  # what a later collection would find: kept in gc.garbage
        gc.collect()
        left = [o for o in gc.garbage if isinstance(o, Client)]
    finally:
        gc.set_debug(0)
        gc.garbage.clear()
        gc.enable()
    assert left == []
