"""A ROS domain of one's own on this machine, held for the process's life.

Trials and sweep workers discover on localhost only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), so a
domain is shared only with other processes on the same machine. Choosing it from the process id, as
before, let two runs side by side land on the same domain now and then; the nodes of one trial then
answered the other's samples. Here a domain is claimed with an advisory lock on a file per domain
(fcntl.flock): the kernel releases it when the holder exits, however it exits, so no stale claim
outlives a killed run.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

DOMAINS = range(1, 102)   # flip_trial's and flip_sweep's (tests use 110-229; FastDDS's ports allow up to 232)
LOCK_DIR = Path(tempfile.gettempdir()) / "rhex_flip_domains"

_held: dict[int, int] = {}   # domain -> its locked file descriptor: the claim lasts while it stays open


def claim(preferred: int, domains: range = DOMAINS) -> int:
    """`preferred` unless another process on this machine holds it, else the next free one in `domains`
    (wrapping); held until this process exits or release() is called. RuntimeError when none is free."""
    if preferred in _held:
        return preferred
    try:
        LOCK_DIR.mkdir()
    except FileExistsError:
        pass                         # made by an earlier run, perhaps another user's: not ours to chmod
    else:
        os.chmod(LOCK_DIR, 0o1777)   # like /tmp: every user's runs claim domains from the same files
    n = len(domains)
    start = (preferred - domains.start) % n
    for domain in dict.fromkeys([preferred] + [domains[(start + k) % n] for k in range(n)]):
        if domain in _held:
            continue
        try:
            fd = os.open(LOCK_DIR / f"{domain}.lock", os.O_RDONLY | os.O_CREAT, 0o666)
        except OSError:   # another user's file we may not open: theirs
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held[domain] = fd
        return domain
    raise RuntimeError(f"every ROS domain {domains.start}-{domains.stop - 1} is held by another run on this machine")


def release(domain: int) -> None:
    fd = _held.pop(domain, None)
    if fd is not None:
        os.close(fd)


def use(domain: int) -> None:
    """Set ROS_DOMAIN_ID (before rclpy starts; child processes inherit it), discovery on this machine only."""
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
