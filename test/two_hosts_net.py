"""Two "hosts" on one machine: two network namespaces joined by a veth pair (root only).

Used by test/test_two_hosts.py and bench/two_hosts.py. Each host gets its own
network namespace (addresses 198.18.0.1/30 and 198.18.0.2/30 on the veth pair,
loopback up, no default route: traffic goes only between the two) and, for
every process started in it, its own /dev/shm (a private mount namespace with
a fresh tmpfs), so Fast DDS cannot use shared memory between the two hosts and
bypass the link. :meth:`TwoHosts.close` deletes both namespaces (which deletes
the veth pair); it is called on every way out.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys

CAMERA_ADDR = '198.18.0.1'
CONTROL_ADDR = '198.18.0.2'
PREFIX = 30


class NetnsUnavailable(RuntimeError):
    """Network namespaces cannot be made here (not root, or no ``ip netns``); the message says why."""


class NetemUnavailable(RuntimeError):
    """The kernel has no ``netem`` queueing discipline (module sch_netem not built or not loaded)."""


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=check, timeout=10)


class Host:
    """One namespace: its name, veth end and address, the peer's address."""

    def __init__(self, netns: str, dev: str, addr: str, peer: str) -> None:
        self.netns, self.dev, self.addr, self.peer = netns, dev, addr, peer

    def dds_env(self) -> dict[str, str]:
        """What a ROS process of this host needs to find the other host's participants."""
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_STATIC_PEERS': self.peer}

    def argv(self, argv: list[str], private_shm: bool = True) -> list[str]:
        """``argv`` run inside this host's namespace (with a /dev/shm of its own)."""
        if not private_shm:
            return ['ip', 'netns', 'exec', self.netns, *argv]
        inner = 'mount -t tmpfs tmpfs /dev/shm && exec ' + shlex.join(argv)
        return ['ip', 'netns', 'exec', self.netns, 'unshare', '--mount', '--propagation', 'private',
                'sh', '-c', inner]

    def enter(self, pid: int, argv: list[str]) -> list[str]:
        """``argv`` run in the network and mount namespaces of process ``pid`` (same /dev/shm as it)."""
        return ['nsenter', f'--target={pid}', '--net', '--mount', *argv]

    def http_json(self, url: str, body: dict | None = None, timeout: float = 10.0) -> dict:
        """GET (or POST ``body`` as JSON to) a URL that only this namespace reaches."""
        code = ('import json, sys, urllib.request\n'
                'body = None if sys.argv[2] == "-" else sys.argv[2].encode()\n'
                'req = urllib.request.Request(sys.argv[1], data=body, headers={"Content-Type": "application/json"})\n'
                'print(urllib.request.urlopen(req, timeout=5).read().decode())\n')
        res = subprocess.run(self.argv([sys.executable, '-c', code, url, '-' if body is None else json.dumps(body)],
                                       private_shm=False), capture_output=True, text=True, timeout=timeout)
        if res.returncode != 0:
            raise OSError(f'{url} from {self.netns}: {res.stderr.strip()[-300:]}')
        return json.loads(res.stdout)

    def link(self, up: bool) -> None:
        _ip('-n', self.netns, 'link', 'set', self.dev, 'up' if up else 'down')

    def netem(self, delay_ms: float, loss_pct: float) -> None:
        """Delay and lose packets leaving this host (``tc netem`` on its veth end); NetemUnavailable without it."""
        res = subprocess.run(['tc', '-n', self.netns, 'qdisc', 'replace', 'dev', self.dev, 'root', 'netem',
                              'delay', f'{delay_ms}ms', 'loss', f'{loss_pct}%'], capture_output=True, text=True,
                             timeout=10)
        if res.returncode != 0:
            raise NetemUnavailable(f'tc netem on {self.dev}: {res.stderr.strip()}')

    def clear_netem(self) -> None:
        subprocess.run(['tc', '-n', self.netns, 'qdisc', 'del', 'dev', self.dev, 'root'], capture_output=True,
                       timeout=10)

    def tx_bytes(self) -> int:
        """Bytes sent by this host over the link so far."""
        out = _ip('-n', self.netns, '-j', '-s', 'link', 'show', self.dev).stdout
        return int(json.loads(out)[0]['stats64']['tx']['bytes'])


class TwoHosts:
    """The camera host and the control host, joined by one veth pair; :meth:`close` removes everything."""

    def __init__(self, tag: str | None = None) -> None:
        if os.geteuid() != 0:
            raise NetnsUnavailable('network namespaces need root (CI runs as root)')
        tag = tag or str(os.getpid() % 1_000_000)
        self.names = [f'smart{tag}cam', f'smart{tag}ctl']
        devs = [f'sm{tag}c', f'sm{tag}k']  # 15 characters at most
        self.camera = Host(self.names[0], devs[0], CAMERA_ADDR, CONTROL_ADDR)
        self.control = Host(self.names[1], devs[1], CONTROL_ADDR, CAMERA_ADDR)
        try:
            for host in (self.camera, self.control):
                _ip('netns', 'add', host.netns)
            _ip('link', 'add', devs[0], 'type', 'veth', 'peer', 'name', devs[1])
            for host in (self.camera, self.control):
                _ip('link', 'set', host.dev, 'netns', host.netns)
                _ip('-n', host.netns, 'addr', 'add', f'{host.addr}/{PREFIX}', 'dev', host.dev)
                _ip('-n', host.netns, 'link', 'set', 'lo', 'up')
                _ip('-n', host.netns, 'link', 'set', host.dev, 'up')
        except (OSError, subprocess.CalledProcessError) as err:
            self.close()
            detail = err.stderr.strip() if isinstance(err, subprocess.CalledProcessError) else str(err)
            raise NetnsUnavailable(f'cannot create network namespaces: {detail}') from err

    def close(self) -> None:
        """Delete both namespaces (and so the veth pair); nothing is left in ``ip netns list``."""
        for name in self.names:
            _ip('netns', 'del', name, check=False)

    def left_over(self) -> list[str]:
        out = _ip('netns', 'list', check=False).stdout
        return [name for name in self.names if any(line.split()[:1] == [name] for line in out.splitlines())]
