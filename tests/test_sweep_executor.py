"""``tmm_prob.sweep.executor``: scheduler addresses checked before any connection, connection failures
as one-line ValidationErrors in bounded time, and Dask TLS through ``security``."""

import re
import shutil
import subprocess
import time

import pytest

from tmm_prob import sweep
from tmm_prob.errors import InputTypeError, ValidationError
from tmm_prob.sweep import check_scheduler_address, executor


def _open(*args, **kwargs):
    """Enter and leave ``executor(*args, **kwargs)``."""
    with executor(*args, **kwargs):
        pass


BAD_ADDRESSES = [
    "foo://bar",
    "localhost",
    "127.0.0.1:8786",
    "tcp://127.0.0.1",  # no port
    "tcp://127.0.0.1:",
    "tcp://127.0.0.1:0",
    "tcp://127.0.0.1:65536",
    "tcp://127.0.0.1:port",
    "tcp://:8786",
    "tcp://127.0.0.1:8786/path",
    "tcp://127.0.0.1:8786 ",
    "http://127.0.0.1:8786",
    "inproc://",
    "",
    8786,
]


@pytest.mark.parametrize("address", BAD_ADDRESSES, ids=repr)
def test_bad_address_is_refused_at_once_before_any_connection(monkeypatch, address):
    def no_connection(*args, **kwargs):
        raise AssertionError("executor tried to connect before checking the address")

    monkeypatch.setattr(sweep, "_connect", no_connection)
    t0 = time.monotonic()
    match = r"^scheduler must be .*tcp://HOST:PORT.*got " + re.escape(repr(address)) + "$"
    with pytest.raises(ValidationError, match=match):
        _open(address)
    assert time.monotonic() - t0 < 1.0


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:8786", "tls://scheduler.example.org:8786",
                                     "tcp://[::1]:8786", "tcp://my-host_1.lan:1", "inproc://10.0.0.1/4242/1"])
def test_good_addresses_are_accepted(address):
    assert check_scheduler_address(address) == address


def test_nothing_listening_is_a_one_line_validation_error_in_bounded_time():
    pytest.importorskip("distributed")
    t0 = time.monotonic()
    match = r"cannot connect to the Dask scheduler at tcp://127\.0\.0\.1:1 within 1 s"
    with pytest.raises(ValidationError, match=match) as info:
        _open("tcp://127.0.0.1:1", connect_timeout_s=1.0)
    assert time.monotonic() - t0 < 5.0
    assert "\n" not in str(info.value)


def test_tls_without_settings_is_a_validation_error_naming_security():
    pytest.importorskip("distributed")
    with pytest.raises(ValidationError, match=r"tls://127\.0\.0\.1:1.*security=") as info:
        _open("tls://127.0.0.1:1", connect_timeout_s=1.0)
    assert "\n" not in str(info.value)


def test_security_is_checked_and_passed_to_the_client(monkeypatch):
    distributed = pytest.importorskip("distributed")
    from distributed.security import Security

    seen = {}

    class FakeClient:
        def __init__(self, address, **kwargs):
            seen.update(kwargs, address=address)

        def get_executor(self):
            return "the executor"

        def close(self):
            seen["closed"] = True

    monkeypatch.setattr(distributed, "Client", FakeClient)
    sec = Security()
    with executor("tls://127.0.0.1:8786", security=sec, connect_timeout_s=3.0) as ex:
        assert ex == "the executor"
    assert seen["address"] == "tls://127.0.0.1:8786" and seen["security"] is sec
    assert seen["timeout"] == 3.0 and seen["closed"]
    with pytest.raises(InputTypeError, match="security must be a distributed.security.Security"):
        _open("tls://127.0.0.1:8786", security={"tls_ca_file": "ca.pem"})
    with pytest.raises(ValidationError, match="security is only used with a Dask scheduler"):
        _open(None, max_workers=0, security=sec)
    with pytest.raises(ValidationError, match="connect_timeout_s must be > 0"):
        _open("tcp://127.0.0.1:8786", connect_timeout_s=0)


_TLS_SCRIPT = """
import sys
import distributed
from distributed.security import Security
from tmm_prob.sweep import executor

c, k = sys.argv[1], sys.argv[2]
sec = Security(tls_ca_file=c, tls_client_cert=c, tls_client_key=k, tls_scheduler_cert=c, tls_scheduler_key=k,
               tls_worker_cert=c, tls_worker_key=k, require_encryption=True)
with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, host="127.0.0.1",
                              security=sec, dashboard_address=None) as cluster:
    assert cluster.scheduler_address.startswith("tls://"), cluster.scheduler_address
    with executor(cluster.scheduler_address, security=sec, connect_timeout_s=10.0) as ex:
        print("result", ex.submit(pow, 2, 5).result(timeout=10))
"""


def test_jobs_run_on_a_tls_cluster(tmp_path):
    """In a subprocess of its own: Dask's event loops are process-wide and other tests start clusters too."""
    pytest.importorskip("distributed")
    if shutil.which("openssl") is None:
        pytest.skip("needs the openssl command to make a test certificate")
    import sys

    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key), "-out",
                    str(cert), "-days", "1", "-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1"],
                   check=True, capture_output=True, timeout=30)
    proc = subprocess.run([sys.executable, "-c", _TLS_SCRIPT, str(cert), str(key)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "result 32" in proc.stdout
