"""An unused ``ROS_DOMAIN_ID`` per session or test run, heard only on this machine.

Each claim holds an exclusive ``flock`` on ``<tmp>/tov_shared_control/domain_<id>.lock`` for
as long as the returned :class:`DomainLease` lives, so concurrent sessions and test runs on
one machine never share a domain (the lock dies with the process, even on SIGKILL).
"""
from __future__ import annotations

import fcntl
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

FIRST_DOMAIN = 1
LAST_DOMAIN = 101  # Fast DDS port formula keeps ids ≤ 101 portable with the default port base


@dataclass
class DomainLease:
    domain_id: int
    _file: object

    def environment(self, base: dict[str, str] | None = None) -> dict[str, str]:
        """A copy of ``base`` (default ``os.environ``) isolated to this domain and localhost."""
        env = dict(os.environ if base is None else base)
        env["ROS_DOMAIN_ID"] = str(self.domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env.pop("ROS_LOCALHOST_ONLY", None)
        return env

    def release(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def claim_domain(start: int | None = None) -> DomainLease:
    """Claim the first free domain id, starting at ``start`` (default: spread by pid)."""
    folder = Path(tempfile.gettempdir()) / "tov_shared_control"
    folder.mkdir(parents=True, exist_ok=True)
    count = LAST_DOMAIN - FIRST_DOMAIN + 1
    offset = (os.getpid() if start is None else start - FIRST_DOMAIN) % count
    for i in range(count):
        domain_id = FIRST_DOMAIN + (offset + i) % count
        handle = open(folder / f"domain_{domain_id}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return DomainLease(domain_id, handle)
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {FIRST_DOMAIN}..{LAST_DOMAIN}")
