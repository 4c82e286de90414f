"""The Ray cluster a command runs on (``--ray auto|local|HOST:PORT|ray://HOST:PORT``): whether Ray is installed,
the address checked before Ray starts (an unreachable cluster fails at once instead of after Ray's minute of
reconnecting), and :func:`connect`, which starts or joins it, or uses the Ray this process already runs.
``uncertnav-sweep --ray`` (:mod:`uncertnav_env.sweep.executors`), ``uncertnav-rl train --seeds --ray``
(:mod:`uncertnav_env.rl.seeds_ray`) and ``uncertnav-rl train --algo rllib-ppo`` (:mod:`uncertnav_env.rl.rllib`)
share it."""

from __future__ import annotations

import importlib.util
import socket
import time
from typing import Any

INSTALL_HINT = 'pip install -c .ci/constraints.txt -e ".[ray]"'


def ray_available() -> bool:
    """Whether Ray is installed (the ``ray`` extra)."""
    return importlib.util.find_spec("ray") is not None


def check_ray_address(address: str, timeout: float = 5.0, option: str = "--ray") -> None:
    """``address`` must be ``auto``, ``local`` or ``[ray://]HOST:PORT``; a HOST:PORT must accept a TCP connection
    within ``timeout`` [s]. Raises ValueError naming ``option`` and the address otherwise."""
    if address in ("auto", "local"):
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"{option} {address}: expected auto, local, HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise ValueError(
            f"{option} {address}: cannot reach a Ray cluster there ({exc.strerror or exc})"
        ) from None


def check_ray(address: str, option: str = "--ray") -> None:
    """Ray is installed and ``address`` passes :func:`check_ray_address` (ValueError naming ``option``)."""
    if not ray_available():
        raise ValueError(f"{option} {address}: Ray is not installed ({INSTALL_HINT})")
    check_ray_address(address, option=option)


class RaySession:
    """Ray for one command: ``connect`` starts a local Ray (``local``, ``num_cpus`` CPUs, default all; no
    dashboard), joins a cluster (``auto``: the one this node belongs to, ``ray start`` or RAY_ADDRESS;
    ``HOST:PORT`` of its head; ``ray://HOST:PORT`` through Ray Client) or, when this process already runs Ray
    (``ray.is_initialized()``), uses that one as it is. :meth:`close` shuts down only a Ray it started or joined.
    ``env_vars`` are set in the workers of a Ray it starts or joins. ``startup_s``: the seconds ``ray.init`` took
    (0 for a Ray already running)."""

    def __init__(
        self,
        address: str = "local",
        num_cpus: int | None = None,
        env_vars: dict[str, str] | None = None,
        option: str = "--ray",
    ) -> None:
        check_ray(address, option)
        import ray

        self.ray, self.address, self.startup_s = ray, address, 0.0
        self.owns = not ray.is_initialized()
        if not self.owns:
            return
        kwargs: dict[str, Any] = {"runtime_env": {"env_vars": dict(env_vars or {})}, "log_to_driver": True}
        if address == "local":
            kwargs |= {"num_cpus": num_cpus, "include_dashboard": False}
        elif num_cpus is not None:
            raise ValueError(f"--num-cpus applies to {option} local only, not to {option} {address}")
        t0 = time.perf_counter()
        try:
            ray.init(address=address, **kwargs)
        except ConnectionError as exc:
            raise ValueError(f"{option} {address}: {exc}") from None
        self.startup_s = time.perf_counter() - t0

    @property
    def cpus(self) -> int:
        """The CPUs of the cluster (all nodes)."""
        return int(self.ray.cluster_resources().get("CPU", 0))

    def close(self) -> None:
        if self.owns and self.ray.is_initialized():
            self.ray.shutdown()
