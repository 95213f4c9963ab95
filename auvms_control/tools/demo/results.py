"""After the run: its metrics (the planar robot's from the monitor's records, a URDF robot's from its bag's report),
DIR/series.npz and DIR/metrics.json, the printed summary, and the report of the bag."""
from __future__ import annotations

import json
import os
import sys

import numpy as np

from auvms_control.tools.cli import UserError
from auvms_control.tools.demo.metrics import _missing, _missing_periods, demo_metrics, series_from_records


def _planar_metrics(monitor, setup, extra, expected, period, out, settle) -> dict:
    """The planar run's metrics from the monitor's records (the same tracking_metrics as the offline loop) and
    its series (DIR/series.npz)."""
    series = series_from_records(monitor.decode())
    extra.update(duration_s=float(series['t'][-1]) if len(series['t']) else 0.0, samples=len(series['t']))
    incomplete = _missing(monitor.records, expected, period)
    if incomplete:
        extra['missing_samples'] = incomplete
    metrics = demo_metrics(series, setup.plant, setup.ctrl, extra, settle) if len(series['t']) else {**extra}
    metrics['settle_time_s'] = settle
    if len(series['t']):
        _save_series(series, out)
    return metrics


def _robot_metrics(bag, out, robot, extra, expected, period, settle) -> dict:
    """A URDF robot's run: its report from the bag (DIR/report/: the same series, metrics and figures as
    ``auvms report BAG --scenario``), and its metrics with the run's (``extra``: the monitor's message counts, the
    lockstep real-time factor, the recorder's lost samples) over the report's; DIR/series.npz."""
    r = _report(bag, out, robot, settle)
    if r is None:
        return dict(extra)
    m = dict(r['metrics'])
    series = r['series']
    # Every control period from t = 0 has its state, its true error and its commands in the bag?
    ok = np.isfinite(series['mu_d'] - series['mu_true']).all(axis=1) & np.isfinite(series['thrusters']).all(axis=1)
    miss = _missing_periods(series['t'][ok], expected, period)
    m['bag_message_counts'] = m.pop('message_counts')
    m['bag_dropped_samples'] = m.pop('dropped_samples')
    m.update({k: v for k, v in extra.items() if k not in ('duration_s', 'samples')})
    m['samples'] = int(ok.sum())
    if miss:
        m['missing_samples'] = miss
    _save_series(series, out)
    return m


def _save_series(series: dict, out: str):
    """DIR/series.npz: the series behind the figures, for comparisons (test_demo.py and test_robot_demo.py against
    the offline loops); the disturbance and measured-error series where the run has them."""
    np.savez(os.path.join(out, 'series.npz'), t=series['t'], mu_d=series['mu_d'], mu_true=series['mu_true'],
             thrusters=series['thrusters'], joint_torques=series['joint_torques'],
             **{k: series[k] for k in ('tau_dis_hat', 'tau_dis', 'error_measured') if k in series})


def _write_metrics(metrics: dict, out: str):
    path = os.path.join(out, 'metrics.json')
    with open(path, 'w', encoding='utf-8') as fh:
        json.dump(metrics, fh, indent=2)
        fh.write('\n')
    _print_summary(metrics, path)


def _recorder_dropped(log_path: str) -> int | None:
    """The samples the recorder counted lost (its closing summary line), None if it has none."""
    from auvms_control.tools.bench.records import _recorder_dropped as dropped
    return dropped(log_path)


def _print_summary(m: dict, path: str):
    def mm(v):
        return '-' if v is None else f'{v * 1e3:.3f} mm'
    settle = f'{m.get("settle_time_s", 10.0):g} s'
    what = m['variant'] if not m.get('robot') else f'{m["robot"]}, {m["variant"]}'
    lines = [f'auvms demo: {what} over ROS ({m["mode"]}), {m["duration_s"]:g} s sim',
             f'  rms error after {settle:<6} {mm(m.get("rms_error_m"))}',
             f'  max error after {settle:<6} {mm(m.get("max_error_m"))}',
             f'  converged (< 1 cm) at  ' + ('-' if m.get('convergence_time_s') is None
                                            else f'{m["convergence_time_s"]:.2f} s'),
             f'  max |tau|              ' + ('-' if m.get('max_control_norm') is None
                                            else f'{m["max_control_norm"]:.1f}')]
    if m.get('disturbance_estimate_error') is not None:
        lines.append(f'  disturbance estimate   {100 * m["disturbance_estimate_error"]:.1f} % off')
    rtf = m.get('real_time_factor')
    lines.append(f'  real-time factor       ' + ('-' if rtf is None else f'{rtf:.2f}x'))
    lines.append(f'  samples                {m["samples"]}/{m["expected_samples"]}')
    lines.append('  messages               ' + ', '.join(f'{k} {v}' for k, v in m['message_counts'].items()))
    lines.append(f'  written to {path}')
    print('\n'.join(lines))


def _report(bag: str, out: str, scenario, settle: float) -> dict | None:
    """The bag's report in DIR/report/ (write_report's result; ``scenario``: the run's parameter file or its URDF
    robot), None when it cannot be made (said on stderr)."""
    try:
        from auvms_control.tools.report import write_report
    except ImportError:
        return None
    try:
        r = write_report(bag, os.path.join(out, 'report'), scenario=scenario, settle_time=settle)
    except UserError as exc:
        print(f'auvms demo: no report: {exc}', file=sys.stderr)
        return None
    print(f'auvms demo: report in {r["out_dir"]}')
    return r
