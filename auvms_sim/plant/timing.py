"""µs per control period (5 RKMK4 substeps at 1 kHz, commands held) for both robots, kernel and reference.

    .venv/bin/python -m auvms_sim.plant.timing

Prints absolute figures and, since the machine is shared, the ratios within this one run (the figures that
carry over between machines). For scale, the planar robot's hand-derived kernel (auvms_sim.model.fastdyn, through
auvms_sim.plant.plant.Plant with its sensors) is timed in the same run.
"""
from __future__ import annotations

import os

from auvms_sim.common.params import config_dir, plant_params
from auvms_sim.model import dynamics as D
from auvms_sim.model import kernel as Kn
from auvms_sim.model.description import description_from_planar_params, load_description


def main(substeps: int = 5) -> dict:
    pp = plant_params()
    cfg = config_dir()
    robots = [('planar (auvms.yaml)', description_from_planar_params(
                  pp.model, os.path.join(cfg, 'auvms_planar.urdf'), pp.thrusters, pp.motors)),
              ('bluerov2_heavy_arm', load_description(os.path.join(cfg, 'bluerov2_heavy_arm.yaml')))]
    out = {}
    for name, desc in robots:
        m = D.RobotModel(desc)
        fast = Kn.time_control_period(m, 'fast', substeps)
        ref = Kn.time_control_period(m, 'reference', substeps, periods=5, repeats=1)
        out[name] = (fast, ref)
        print(f'{name:22s} nv={m.nv:2d}: kernel {fast:8.1f} us, reference {ref:9.0f} us per control period '
              f'({substeps} x RK4 at 1 kHz); reference/kernel = {ref / fast:.0f}')
    from auvms_sim.plant.plant import bench_plant
    planar_fastdyn = substeps * bench_plant(pp, n_steps=1000, repeats=3)
    print(f'{"planar fastdyn (Plant)":22s}      : {planar_fastdyn:8.1f} us per control period (hand-derived kernel, '
          f'sensors, one Python call per 1 ms step); general kernel / fastdyn = {out[robots[0][0]][0] / planar_fastdyn:.1f}')
    b, p = out[robots[1][0]][0], out[robots[0][0]][0]
    print(f'bluerov2 / planar (kernel) = {b / p:.2f}; a control period is 5000 us: the BlueROV2 kernel runs '
          f'{5000 / b:.0f}x faster than real time')
    return out


if __name__ == '__main__':
    main()
