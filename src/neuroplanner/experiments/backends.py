"""Where ``reproduce``'s jobs run: a local process pool (default) or a Ray cluster.

A job is a picklable ``fn(job)`` that reads and writes under ``reproduce``'s ``--out``
directory, so every worker must see that directory: on a cluster, put ``--out`` on a shared
filesystem (NFS, a mounted bucket). Results come back as small JSON-able dicts, so the object
store carries little.

Two Ray pitfalls are handled here:

- Ray sets ``OMP_NUM_THREADS`` in each worker to the task's CPUs (1 by default), and torch
  reads it once at import. Every job sets torch's threads itself (:func:`_in_worker`), so a job
  uses exactly ``threads`` threads under Ray as in the local pool, and asks Ray for as many CPUs.
- An address that cannot be reached makes ``ray.init`` retry for minutes. The address is
  first probed with a TCP connection of at most :data:`CONNECT_TIMEOUT` seconds (its name
  looked up within the same limit), and a refusal is one line before Ray is even imported.
- Ray's object store lives in ``/dev/shm``; in small containers (Docker's default is 64 MB)
  Ray warns and falls back to ``/tmp`` or refuses to start with the default store size. A
  local Ray here is started with a store that fits ``/dev/shm``, or in ``/tmp`` when it cannot.
"""

from __future__ import annotations

import os
import shutil
import socket
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from neuroplanner.errors import NeuroplannerError

BACKENDS = ("local", "ray")
STORE_BYTES = 256 * 2**20  # results are small dicts: a small object store is plenty
MIN_SHM_BYTES = 2 * STORE_BYTES
CONNECT_TIMEOUT = 10.0
"""seconds to reach a Ray cluster's address (name lookup, then the TCP connection)"""


class Backend:
    """``map(fn, jobs)`` in order, on ``workers`` processes (local) or a Ray cluster."""

    def __init__(
        self, name: str = "local", workers: int = 2, address: str | None = None, threads: int = 1
    ) -> None:
        if name not in BACKENDS:
            raise NeuroplannerError(f"unknown backend {name!r}: use one of {list(BACKENDS)}")
        if workers < 1 or threads < 1:
            raise NeuroplannerError("workers and threads must be at least 1")
        if address is not None and name != "ray":
            raise NeuroplannerError("--address names a Ray cluster: pass --backend ray with it")
        self.name, self.workers, self.address, self.threads = name, workers, address, threads

    def check(self) -> None:
        """Refuse, before any work, a backend that cannot run: Ray missing, or a cluster
        address that cannot be reached (see :func:`probe`)."""
        if self.name == "ray":
            if self.address is not None:
                probe(self.address)
            _import_ray()

    def map(self, fn: Callable[[Any], Any], jobs: Sequence[Any]) -> list[Any]:
        if not jobs:
            return []
        if self.name == "local":
            with ProcessPoolExecutor(max_workers=min(self.workers, len(jobs))) as pool:
                return list(pool.map(_in_worker, [(fn, j, self.threads) for j in jobs]))
        return self._ray_map(fn, jobs)

    def _ray_map(self, fn: Callable[[Any], Any], jobs: Sequence[Any]) -> list[Any]:
        if self.address is not None:
            probe(self.address)
        ray = _import_ray()
        started = not ray.is_initialized()
        if started:
            try:
                ray.init(**ray_init_kwargs(self.address, self.workers))
            except (ConnectionError, TimeoutError, RuntimeError) as e:
                first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
                raise NeuroplannerError(
                    f"cannot join the Ray cluster at {self.address or 'a local instance'}: {first}"
                ) from None
        try:
            task = ray.remote(num_cpus=self.threads)(_in_worker)
            return list(ray.get([task.remote((fn, j, self.threads)) for j in jobs]))
        finally:
            if started:
                ray.shutdown()


def probe(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Refuse a Ray address whose host cannot be looked up or whose port takes no TCP
    connection within ``timeout`` seconds (``auto`` and ``local`` name no host: not probed)."""
    hostport = address.removeprefix("ray://")
    if hostport in ("auto", "local", ""):
        return
    host, sep, port_text = hostport.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise NeuroplannerError(
            f"--address {address!r} is not HOST:PORT (e.g. ray://head:10001, head:6379 or auto)"
        )
    why = _connect(host, int(port_text), timeout)
    if why is not None:
        raise NeuroplannerError(
            f"cannot reach the Ray cluster at {address} within {timeout:g} s ({why}): check "
            "the address and that the head node is up"
        )


def _connect(host: str, port: int, timeout: float) -> str | None:
    """Why ``host:port`` took no TCP connection within ``timeout`` (None: it did). The name
    lookup runs in a daemon thread, since ``getaddrinfo`` itself has no timeout."""
    result: list[str | None] = []

    def attempt() -> None:
        try:
            with socket.create_connection((host, port), timeout=timeout):
                result.append(None)
        except socket.gaierror as e:
            result.append(f"unknown host: {e.strerror}")
        except TimeoutError:
            result.append("no answer")
        except OSError as e:
            result.append(e.strerror or type(e).__name__)

    t = threading.Thread(target=attempt, daemon=True)
    t.start()
    t.join(2 * timeout)  # lookup, then connect: each bounded by timeout
    return result[0] if result else "no answer"


def ray_init_kwargs(address: str | None, workers: int) -> dict:
    """``ray.init`` arguments: join ``address`` if given, else start a local instance of
    ``workers`` CPUs whose object store fits in ``/dev/shm`` (or lives in ``/tmp``)."""
    kw: dict = {"ignore_reinit_error": True, "log_to_driver": False}
    if address is not None:
        return {**kw, "address": address}
    kw.update(num_cpus=workers, object_store_memory=STORE_BYTES, include_dashboard=False)
    if _shm_free() < MIN_SHM_BYTES:
        kw["_plasma_directory"] = "/tmp"
    return kw


def _shm_free() -> int:
    try:
        return shutil.disk_usage("/dev/shm").free
    except OSError:
        return 0


def _import_ray():
    try:
        import ray
    except ImportError:
        raise NeuroplannerError(
            "the ray backend needs Ray: pip install 'ray[default]>=2.40' (or use --backend local)"
        ) from None
    return ray


def _in_worker(item: tuple[Callable[[Any], Any], Any, int]) -> Any:
    """Run one job with torch on exactly ``threads`` threads, whatever the worker's env says."""
    fn, job, threads = item
    os.environ["OMP_NUM_THREADS"] = str(threads)
    import torch

    torch.set_num_threads(threads)
    return fn(job)
