"""`auvms bench` runs end to end (real node processes, briefly) and reports every figure with a sane type.

No speed is asserted: the figures depend on the machine (the README reports them from a benchmark run, not a test).
"""
import json
import math
import subprocess
import sys

import pytest

from auvms_control.bench import format_table


def _positive(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


@pytest.mark.timeout(240)
def test_bench_reports_every_figure(tmp_path, ros_env):
    out = tmp_path / 'bench.json'
    argv = [sys.executable, '-m', 'auvms_control.cli', 'bench', '--json', str(out), '--duration', '1',
            '--lockstep-duration', '40', '--latency-duration', '3', '--pingpong-samples', '50',
            '--recorder-seconds', '0.3', '--recorder-max-rate', '1400']
    proc = subprocess.run(argv, env=ros_env, capture_output=True, text=True, timeout=230)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(out.read_text())

    for key in ('core_rtf', 'plant_step_us', 'controller_step_us', 'ros_lockstep_rtf', 'lockstep_period_us',
                'pingpong_rtt_us', 'pingpong_p99_us', 'lockstep_period_over_rtt', 'recorder_msgs_per_s',
                'lockstep_round_trip_median_us', 'free_run_rtf', 'ros_lockstep_thin_rtf', 'thin_period_us'):
        assert _positive(res.get(key)), (key, res.get(key))
    assert res['controller_rate_hz'] == 200.0 and res['lockstep_rate_hz'] == 100.0
    # the lockstep period is the wall time of one control period at the measured factor
    assert res['lockstep_period_us'] == pytest.approx(1e4 / res['ros_lockstep_rtf'], rel=1e-9)
    assert res['lockstep_period_over_rtt'] == pytest.approx(res['lockstep_period_us'] / res['pingpong_rtt_us'])

    lat = res['latency_us']
    assert _positive(lat['median']) and _positive(lat['p99']) and lat['median'] <= lat['p99'] <= lat['max']
    assert isinstance(lat['samples'], int) and lat['samples'] >= 100  # 3 s at 200 Hz, start-up aside

    assert res['thin_period_s'] == 0.1 and res['thin_period_us'] == pytest.approx(1e4 / res['ros_lockstep_thin_rtf'])
    for key in ('lockstep_cpu_us_per_period', 'thin_cpu_us_per_period', 'free_run_cpu_us_per_period'):
        cpu = res[key]
        assert set(cpu) == {'simulator', 'controller', 'trajectory', 'recorder', 'total'}, key
        # /proc counts CPU in 10 ms ticks: a node that did little over a short run can read 0, never less
        assert all(isinstance(v, float) and v >= 0 for v in cpu.values()) and cpu['total'] > 0, cpu
        assert cpu['total'] == pytest.approx(sum(v for k, v in cpu.items() if k != 'total'), abs=0.5)

    # the recorder: every rate tried up to the cap, the last lossless one reported, the limit named
    steps = res['recorder_steps']
    assert [s['rate'] for s in steps][:2] == [1000, 1400] and res['recorder_limit']
    assert res['recorder_msgs_per_s'] == pytest.approx(max(s['achieved'] for s in steps
                                                            if s['recorded'] == s['sent']), abs=0.1)
    assert not [k for k in res if k.endswith('_error')]

    # the printed table has a row for each figure
    for name in ('core_rtf', 'ros_lockstep_rtf', 'ros_lockstep_thin_rtf', 'pingpong_rtt_us', 'latency_us median',
                 'latency_us p99', 'recorder_msgs_per_s'):
        assert name in proc.stdout
    assert proc.stdout.strip() == format_table(res).strip()


def test_table_marks_targets():
    table = format_table({'core_rtf': 60.0, 'plant_step_us': 5.0, 'controller_step_us': 20.0,
                          'controller_rate_hz': 200.0, 'ros_lockstep_rtf': 5.0, 'lockstep_rate_hz': 100.0,
                          'latency_us': {'median': 900.0, 'p99': 2500.0, 'max': 4000.0, 'samples': 1000},
                          'latency_rate_hz': 200.0})
    lines = {line.split('  ')[0].strip(): line for line in table.splitlines()}
    assert lines['core_rtf'].endswith('ok')
    assert lines['ros_lockstep_rtf'].endswith('MISSED')
    assert lines['latency_us p99'].endswith('MISSED')
    assert 'target' not in lines['latency_us median'] and not lines['latency_us median'].endswith('ok')
