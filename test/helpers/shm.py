"""Fast DDS's files in /dev/shm: its shared-memory transport's segments and
ports (``fastrtps_*``), their mutexes (``sem.fastrtps_*``) and data sharing's
pools (``fast_datasharing*``). A participant that stops cleanly removes its
own; one that is killed leaves them for good."""
from __future__ import annotations

import os

SHM_DIR = "/dev/shm"
#: The names of Fast DDS's files in /dev/shm begin so.
FASTDDS_SHM_PREFIXES = ("fastrtps_", "fast_datasharing", "sem.fastrtps_")


def fastdds_shm_files() -> set[str]:
    """The Fast DDS files in /dev/shm (none where there is no /dev/shm)."""
    try:
        return {name for name in os.listdir(SHM_DIR) if name.startswith(FASTDDS_SHM_PREFIXES)}
    except OSError:
        return set()


def held_shm_files() -> set[str]:
    """The files in /dev/shm that a live process has mapped or open (the
    transport of a process still running: another session's, not a leftover)."""
    held: set[str] = set()
    prefix = SHM_DIR + "/"
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/maps") as maps:
                held.update(line.rsplit(prefix, 1)[1].strip() for line in maps if prefix in line)
            for fd in os.listdir(f"/proc/{pid}/fd"):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith(prefix):
                    held.add(target[len(prefix):])
        except OSError:  # gone meanwhile, or not ours to read
            continue
    return {name.removesuffix(" (deleted)") for name in held}


def domain_port_files(names: set[str], domain: int) -> set[str]:
    """The shared-memory port files (``fastrtps_port<port>``, its lock and
    mutex) of participants in ``domain``: their ports are 7400 + 250 *
    domain + 0..249 (the RTPS port mapping), so nothing else makes them."""
    low = 7400 + 250 * domain
    found = set()
    for name in names:
        digits = name.split("fastrtps_port", 1)[1] if "fastrtps_port" in name else ""
        digits = digits.split("_", 1)[0]
        if digits.isdigit() and low <= int(digits) < low + 250:
            found.add(name)
    return found
