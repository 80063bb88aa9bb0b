"""Give each process its own ROS domain, so parallel test workers never hear each other."""
import fcntl
import os
import tempfile

# Domain ids 1..101 are valid on every platform; 0 is left to the user's own graph.
_FIRST, _LAST = 1, 101
_held = []


def claim_ros_domain() -> int:
    """Hold an exclusive lock on a free domain id for this process's lifetime and export it.

    Locks rather than arithmetic on worker numbers: other checkouts, CI and people may
    run tests on the same machine at the same time.
    """
    if _held:
        return int(os.environ['ROS_DOMAIN_ID'])
    domain = claim_free_domain()
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return domain


def claim_free_domain() -> int:
    """A domain id no other process on this machine holds, locked for this process's lifetime."""
    lock_dir = os.path.join(tempfile.gettempdir(), 'ar_tracking_ros_domains')
    os.makedirs(lock_dir, exist_ok=True)
    start = os.getpid() % (_LAST - _FIRST + 1)
    for k in range(_LAST - _FIRST + 1):
        domain = _FIRST + (start + k) % (_LAST - _FIRST + 1)
        handle = open(os.path.join(lock_dir, f'{domain}.lock'), 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held.append(handle)
        return domain
    raise RuntimeError(f'no free ROS domain id in {_FIRST}..{_LAST} (all locked in {lock_dir})')
