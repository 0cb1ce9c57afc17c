"""A run's place on the machine: its own ROS domain and the environment of
its nodes, so that concurrent runs and tests never share a graph.

Unless ROS_DOMAIN_ID is set, each run reserves a free domain id (1..232)
with ``domain_coordinator`` (as launch_testing does) for as long as it runs;
discovery stays on localhost, over UDP, unless the user set otherwise (the
package's Fast DDS profile: :mod:`..nodes.middleware`)."""
from __future__ import annotations

import os
import random
from contextlib import contextmanager
from typing import Iterator

from ..nodes.middleware import domain_in_use, middleware_environment

#: Domain ids Fast DDS accepts (above, its ports pass 65535) and this tool reserves from.
DOMAIN_IDS = range(0, 233)
RESERVED_DOMAIN_IDS = range(1, 233)  # 0 is everyone's default domain: never taken for a run


class _DomainSelector:
    """domain_coordinator selector: the ids of RESERVED_DOMAIN_IDS from a
    random start, so concurrent runs seldom try the same one first, passing
    over ids whose ports are in use on this host (a participant of another
    program is there: middleware.domain_in_use) while there are others."""

    def __init__(self) -> None:
        self._i = random.SystemRandom().randrange(len(RESERVED_DOMAIN_IDS))

    def __call__(self) -> int:
        for _ in RESERVED_DOMAIN_IDS:
            self._i += 1
            candidate = RESERVED_DOMAIN_IDS[self._i % len(RESERVED_DOMAIN_IDS)]
            if not domain_in_use(candidate):
                return candidate
        return candidate


def check_domain_id(text: str) -> int:
    """A user-set ROS_DOMAIN_ID as an int; ValueError (one line) outside DOMAIN_IDS."""
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer, got {text!r}") from None
    if value not in DOMAIN_IDS:
        raise ValueError(f"ROS_DOMAIN_ID {value} is outside 0..{DOMAIN_IDS[-1]}, the ids Fast DDS accepts")
    return value


@contextmanager
def reserved_domain(env: dict[str, str]) -> Iterator[int]:
    """The run's domain id, set in ``env``: the user's ROS_DOMAIN_ID
    (checked), else one reserved with domain_coordinator for the duration of
    the block (it holds a local port per id, so no two concurrent runs or
    tests get the same one)."""
    if "ROS_DOMAIN_ID" in env:
        yield check_domain_id(env["ROS_DOMAIN_ID"])
        return
    from domain_coordinator import domain_id

    # Entered and left by hand, never with an exception: its generator
    # retries on OSError, which would swallow one raised in the block.
    reservation = domain_id(_DomainSelector())
    value = reservation.__enter__()
    try:
        env["ROS_DOMAIN_ID"] = str(value)
        yield value
    finally:
        reservation.__exit__(None, None, None)


def ros_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for the nodes: everything the ROS wheels need is
    inherited; discovery stays on localhost, on UDP, unless the user set
    otherwise (middleware_environment; the domain id: :func:`reserved_domain`)."""
    env = middleware_environment(dict(os.environ if base is None else base))
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env
