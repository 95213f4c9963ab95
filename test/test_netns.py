"""Two hosts: the simulator (with the trajectory node and a recorder) in one network namespace, the controller in
another, joined by a veth pair that this test creates (198.18.0.1/30 and 198.18.0.2/30, from the benchmarking
range 198.18.0.0/15), free-run mode, and packet loss injected with nftables in the controller's namespace.

Discovery stays on that link: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST plus ROS_STATIC_PEERS=<the other end>, and
Fast DDS on UDPv4 only (no shared memory, which would bypass the link). Each namespace has only `lo` and its veth
end, IPv6 off, and an nftables output rule in each that drops and counts any packet to an address other than the
namespaces' own (127.0.0.0/8, 198.18.0.0/30): the test asserts that count is 0.

Loss: in the controller's namespace every UDP packet in and out on the veth is dropped with probability p (states,
trajectory and /clock lose p on the way in, commands p on the way out). One run steps p through its levels, HOLD
s of sim time each, after SETTLE s at 0 % to converge. Per level: the measured drop ratio (nftables counters), the
share of states whose command reached the simulator's side, the max and RMS end-effector error (ground truth) over
the level's window after a 1 s transition. Two DDS configurations:

* default (Fast DDS as shipped): a lost sample of a reliable topic is repaired at the writer's next heartbeat,
  every 3 s; a 200 Hz stream then stalls for up to that long. Measured on this machine (two runs, max error):
  0 %: 1.7 mm; 5 %: 1.8 / 3.5 mm; 10 %: 3.1 / 38 mm; 20 %: 0.85 / 0.91 m (commands arrive too late and are
  refused as stale, the vehicle drifts with zeroed actuators). So within 1 cm up to 5 % loss, at times 10 %.
* fast_repair (FAST_REPAIR_XML, a 20 ms heartbeat, for a deployment over a lossy link): 0 %: 1.2 / 2.0 mm;
  5 %: 1.6 / 1.9 mm; 10 %: 1.4 / 1.7 mm; 20 %: 1.6 / 2.0 mm; 30 %: 4.1 / 194 mm. Within 1 cm up to 20 % loss.

Asserted (with margin for the randomness of the loss): the drop ratio is the one set (within 2 %); 1 cm at 0 %
(default) and up to 10 % (fast_repair); at every level, graceful: every process alive, state finite, no
traceback, and nothing sent off the link.

Delay is not injected: `tc netem` is missing from this kernel and nftables cannot queue packets to user space
here (no nfnetlink_queue), so delay is untested.

Needs root, `ip netns` and `nft`; skipped with the reason otherwise. Deselect with -m "not netns".
"""
import json
import os
import shutil
import subprocess
import time

import numpy as np
import pytest

from _robustness import CONFIG, NS, SEC, all_finite, odom_values

pytestmark = [pytest.mark.netns, pytest.mark.ros]

ADDR = ('198.18.0.1', '198.18.0.2')  # simulator side, controller side (/30)
OWN = '{ 127.0.0.0/8, 198.18.0.0/30 }'
SETTLE, HOLD, TRANSITION = 7.0, 4.0, 1.0  # s of sim time
TRACKING_BOUND = 0.01  # m
RECORDED = ['/auvms/ground_truth/odom', '/auvms/ground_truth/joint_states', '/auvms/ground_truth/end_effector/pose',
            '/auvms/trajectory', '/auvms/cmd/thrusters', '/auvms/cmd/joint_torques', '/diagnostics']


def _run(*argv, check=True):
    return subprocess.run(argv, capture_output=True, text=True, timeout=30, check=check)


def _missing_tools():
    if os.geteuid() != 0:
        return 'needs root (network namespaces, veth, nftables)'
    for tool in ('ip', 'nft'):
        if shutil.which(tool) is None:
            return f'needs `{tool}` (Debian: apt-get install -y {"iproute2" if tool == "ip" else "nftables"})'
    probe = f'auvms-probe-{os.getpid()}'
    r = _run('ip', 'netns', 'add', probe, check=False)
    if r.returncode != 0:
        return f'`ip netns add` fails here: {r.stderr.strip()}'
    try:
        r = _run('ip', 'netns', 'exec', probe, 'nft', 'add', 'table', 'inet', 't', check=False)
        if r.returncode != 0:
            return f'nftables does not work inside a namespace: {r.stderr.strip()}'
    finally:
        _run('ip', 'netns', 'del', probe, check=False)
    return None


class Hosts:
    """The two namespaces: ``sim`` and ``ctl`` (names), ``veth`` {side: interface}, ``exec(side, argv)``."""

    def __init__(self, tag):
        self.ns = {'sim': f'auvms-{tag}-sim', 'ctl': f'auvms-{tag}-ctl'}
        self.veth = {'sim': f'av{tag}s', 'ctl': f'av{tag}c'}  # <= 15 characters

    def exec(self, side, *argv):
        return ['ip', 'netns', 'exec', self.ns.get(side, side), *argv]

    def nft(self, side, *args):
        return _run(*self.exec(side, 'nft', *args))

    def create(self):
        sim, ctl = self.ns['sim'], self.ns['ctl']
        for ns in (sim, ctl):
            _run('ip', 'netns', 'add', ns)
            # IPv4 only: no IPv6 on the link at all (else the kernel sends neighbour discovery to ff02::).
            for conf in ('all', 'default'):
                _run(*self.exec(ns, 'sh', '-c', f'echo 1 > /proc/sys/net/ipv6/conf/{conf}/disable_ipv6'))
        _run('ip', 'link', 'add', self.veth['sim'], 'netns', sim, 'type', 'veth', 'peer', 'name', self.veth['ctl'],
             'netns', ctl)
        for side, addr in zip(('sim', 'ctl'), ADDR):
            ns, dev = self.ns[side], self.veth[side]
            _run('ip', '-n', ns, 'addr', 'add', f'{addr}/30', 'dev', dev)
            _run('ip', '-n', ns, 'link', 'set', 'lo', 'up')
            _run('ip', '-n', ns, 'link', 'set', dev, 'up')
            # Leak guard: nothing may leave for an address that is not the namespaces' own (counted, dropped).
            self.nft(side, 'add', 'table', 'inet', 'auvms')
            self.nft(side, 'add', 'chain', 'inet', 'auvms', 'guard', '{ type filter hook output priority 0; }')
            self.nft(side, 'add', 'rule', 'inet', 'auvms', 'guard', 'ip', 'daddr', '!=', OWN, 'counter', 'drop')
            self.nft(side, 'add', 'rule', 'inet', 'auvms', 'guard', 'ip6', 'daddr', '!=', '::1', 'counter', 'drop')
        for chain, hook in (('loss_in', 'input'), ('loss_out', 'output')):
            self.nft('ctl', 'add', 'chain', 'inet', 'auvms', chain, f'{{ type filter hook {hook} priority 10; }}')
        self.set_loss(0.0)

    def set_loss(self, p):
        """Drop each UDP packet on the controller's veth, in and out, with probability p (counters restart)."""
        dev = self.veth['ctl']
        for chain, match in (('loss_in', 'iifname'), ('loss_out', 'oifname')):
            self.nft('ctl', 'flush', 'chain', 'inet', 'auvms', chain)
            self.nft('ctl', 'add', 'rule', 'inet', 'auvms', chain, match, dev, 'meta', 'l4proto', 'udp', 'counter')
            self.nft('ctl', 'add', 'rule', 'inet', 'auvms', chain, match, dev, 'meta', 'l4proto', 'udp', 'numgen',
                     'random', 'mod', '1000', '<', str(int(round(p * 1000))), 'counter', 'drop')

    def counters(self, side, chain):
        """Packet counts of the rules of a chain, in order."""
        out = json.loads(self.nft(side, '-j', 'list', 'chain', 'inet', 'auvms', chain).stdout)
        counts = []
        for item in out['nftables']:
            for e in item.get('rule', {}).get('expr', []):
                if 'counter' in e:
                    counts.append(e['counter']['packets'])
        return counts

    def delete(self):
        for ns in self.ns.values():
            _run('ip', 'netns', 'del', ns, check=False)  # takes its veth end (and so the pair) with it


@pytest.fixture
def hosts():
    reason = _missing_tools()
    if reason:
        pytest.skip(reason)
    h = Hosts(f'{os.getpid() % 100000}')
    try:
        h.create()
        yield h
    finally:
        h.delete()
        left = _run('ip', 'netns', 'list').stdout
        assert h.ns['sim'] not in left and h.ns['ctl'] not in left, left


# Fast DDS repairs a lost sample of a reliable topic when the writer's next heartbeat makes the reader ask for it:
# every 3 s by default. On a lossy link a 200 Hz state stream then stalls for up to that long (a reliable reader
# delivers in order). This profile heartbeats every 20 ms and answers at once: lost samples come back within a
# control period or four.
FAST_REPAIR_XML = """<?xml version="1.0" encoding="UTF-8"?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <publisher profile_name="auvms_fast_repair" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>20000000</nanosec></heartbeatPeriod>
      <nackResponseDelay><sec>0</sec><nanosec>0</nanosec></nackResponseDelay>
    </times>
  </publisher>
  <subscriber profile_name="auvms_fast_nack" is_default_profile="true">
    <times>
      <heartbeatResponseDelay><sec>0</sec><nanosec>0</nanosec></heartbeatResponseDelay>
    </times>
  </subscriber>
</profiles>
"""


def _env(ros_env, peer, profile=None):
    env = dict(ros_env)
    env.update({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': peer,
                'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'})  # no shared memory: every byte crosses the veth
    if profile:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    return env


def _node(spawn, hosts, side, name, env, **over):
    from auvms_control.launch import node_argv
    return spawn(hosts.exec(side, *node_argv(name, str(CONFIG), NS, over)), name=name, env=env)


def _final_counters(proc) -> dict:
    """The counters the simulator logs when it stops ('counters: steps=... stale_commands=...')."""
    import re
    m = re.search(r'counters: (.*)$', proc.output()[1], re.M)
    assert m, proc.output()[1][-2000:]
    return dict(kv.split('=', 1) for kv in m.group(1).split())


def _wait_log(proc, text, timeout=60.0):
    end = time.monotonic() + timeout
    while text not in proc.output()[1]:
        assert proc.running() and time.monotonic() < end, f'{proc.name}: no {text!r}:\n{proc.output()[1][-2000:]}'
        time.sleep(0.05)


@pytest.mark.parametrize('dds, losses, kept_at_least', [
    ('default', (0.0, 0.05, 0.10, 0.20), 0.0),
    ('fast_repair', (0.0, 0.05, 0.10, 0.20, 0.30), 0.10),
])
def test_two_hosts_over_a_lossy_link(hosts, spawn, ros_env, tmp_path, dds, losses, kept_at_least):
    """``kept_at_least``: the loss up to which 1 cm is asserted (measured: see the module docstring)."""
    from auvms_control.report import series_from_bag, task_error
    from auvms_sim.bag import BagReader

    duration = SETTLE + HOLD * len(losses) + 0.5
    profile = None
    if dds == 'fast_repair':
        profile = tmp_path / 'fastdds.xml'
        profile.write_text(FAST_REPAIR_XML)
    env_sim, env_ctl = _env(ros_env, ADDR[1], profile), _env(ros_env, ADDR[0], profile)
    bag = tmp_path / 'netns.mcap'
    ctrl = _node(spawn, hosts, 'ctl', 'controller', env_ctl, wait_for_trajectory=False)
    rec = _node(spawn, hosts, 'sim', 'recorder', env_sim, output=str(bag), topics=RECORDED)
    traj = _node(spawn, hosts, 'sim', 'trajectory', env_sim)
    _wait_log(ctrl, 'variant')
    _wait_log(rec, 'recording to')
    sim = _node(spawn, hosts, 'sim', 'simulator', env_sim, mode='free_run', duration=duration)
    _wait_log(sim, 'free_run: control period')
    t0 = time.monotonic()  # sim time ~ wall time from here (real-time factor 1, or a little slower)
    levels = []  # (loss, wall ns at its start, drop counters at its end)
    for i, p in enumerate(losses):
        start = t0 + SETTLE + i * HOLD
        time.sleep(max(0.0, start - time.monotonic()))
        hosts.set_loss(p)
        levels.append([p, time.time_ns(), None])
        time.sleep(max(0.0, start + HOLD - 0.1 - time.monotonic()))
        levels[-1][2] = hosts.counters('ctl', 'loss_in') + hosts.counters('ctl', 'loss_out')
        for proc in (sim, ctrl, traj, rec):
            assert proc.running(), f'{proc.name} ended at {p:.0%} loss:\n{proc.output()[1][-2000:]}'
    assert sim.wait(timeout=duration + 60) == 0
    rec.stop(timeout=20)
    for proc in (ctrl, traj):
        assert proc.stop(timeout=10) == 0, proc.name
    for proc in (sim, ctrl, traj, rec):
        assert 'Traceback' not in proc.output()[1], proc.name
    # Nothing left the namespaces for another address.
    for side in ('sim', 'ctl'):
        assert hosts.counters(side, 'guard') == [0, 0], side

    # Sim time of each level's start: the ground-truth stamp the recorder received at that wall time.
    reader = BagReader(bag)
    gt = [(m.log_time_ns, int(d.header.stamp.sec) * SEC + d.header.stamp.nanosec)
          for m, d in reader.decoded_messages(['/auvms/ground_truth/odom'])]
    assert all(all_finite(odom_values(d)) for _, d in reader.decoded_messages(['/auvms/ground_truth/odom']))
    logs = np.array([g[0] for g in gt])
    stamps = np.array([g[1] for g in gt])
    S = series_from_bag(bag)
    e, source = task_error(S)
    assert source.startswith('ground truth')
    en = np.linalg.norm(e, axis=1)
    t = S['t']
    answered = np.isfinite(S['thrusters'][:, 0])  # the command crossed the link back to the simulator's side
    rows = []
    for i, (p, wall_ns, counts) in enumerate(levels):
        t_start = stamps[min(np.searchsorted(logs, wall_ns), len(stamps) - 1)] / SEC
        t_end = t_start + HOLD if i + 1 == len(levels) else \
            stamps[min(np.searchsorted(logs, levels[i + 1][1]), len(stamps) - 1)] / SEC
        w = (t >= t_start + TRANSITION) & (t < t_end)
        assert w.sum() > 100, (p, w.sum())
        seen_in, dropped_in, seen_out, dropped_out = counts
        rows.append({'loss': p, 'dropped': (dropped_in + dropped_out) / max(1, seen_in + seen_out),
                     'answered': float(answered[w].mean()), 'max_mm': float(en[w].max() * 1e3),
                     'rms_mm': float(np.sqrt(np.mean(en[w] ** 2)) * 1e3)})
    print(f'\nDDS {dds}\nloss  dropped  answered  max err mm  rms err mm')
    for r in rows:
        print(f'{r["loss"]:4.0%}  {r["dropped"]:7.1%}  {r["answered"]:8.1%}  {r["max_mm"]:10.2f}  {r["rms_mm"]:10.2f}')
    kept = max((p for p in losses if all(r['max_mm'] < TRACKING_BOUND * 1e3 for r in rows if r['loss'] <= p)),
               default=None)
    c = _final_counters(sim)
    print(('tracking within 1 cm up to {:.0%} loss'.format(kept) if kept is not None else 'not within 1 cm at 0 %')
          + f'; simulator: {c["stale_commands"]} stale commands refused, {c["command_timeouts"]} command timeouts')
    for r in rows:
        # The loss injected is the loss asked for (binomial, a few thousand packets a level: within 2 %).
        assert abs(r['dropped'] - r['loss']) < 0.02, r
    assert kept is not None and kept >= kept_at_least, rows
