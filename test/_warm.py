"""Compile (or load from numba's cache) the project's compiled code in two parts that share little, so that two
processes compile them at once on a fresh clone (conftest starts both at the session's start): ``law``, the general
law's compiled update on both robots, and ``plant``, the kernel's steps of both plants and the task-model terms the
tools call. Cold, in one process, both took ~95 s on a 2-core machine, the law ~40 of them.

    python test/_warm.py law|plant
"""
import os
import sys

import numpy as np


def _scenarios():
    from auvms_sim.common.params import config_dir, load_yaml, plant_params
    from auvms_control.tools.general_loop import load_scenario
    data = load_yaml('auvms.yaml')
    return data, plant_params(data), load_scenario(os.path.join(config_dir(), 'scenarios', 'bluerov2_circle.yaml'))


def law() -> None:
    from auvms_sim.plant.robot_plant import initial_state, truth_description
    from auvms_control.law.controller import TaskSpaceController, controller_params
    from auvms_control.law.general.law import GeneralLaw, law_params
    data, pp, scn = _scenarios()
    ctrl = TaskSpaceController(controller_params(data), pp, 'fast')
    q = np.array(pp.initial.q, float)
    for k in range(3):
        ctrl.update(k * ctrl.period, q, np.zeros(5), np.zeros(2), np.zeros(2), np.zeros(2))
    desc = truth_description(scn)
    law = GeneralLaw(law_params(scn['controller']), desc, 'fast', seed=1)
    from auvms_sim.model import dynamics as D
    model = D.RobotModel(desc)
    q0, v0 = initial_state(model, scn.get('initial') or {})
    law.reset(q0, 1)
    for k in range(3):
        law.update(k * 0.005, q0, v0, np.zeros(3), np.zeros(3), np.zeros(3))


def plant() -> None:
    from auvms_sim.plant.plant import Plant
    from auvms_sim.plant.robot_plant import RobotPlant, initial_state, truth_description
    from auvms_control.law.general.task import TaskModel, controller_model
    from auvms_control.tools.evaluate import truth_model
    data, pp, scn = _scenarios()
    p = Plant(pp)
    p.reset(seed=1)
    p.advance(np.zeros(4), np.zeros(2), 5)
    q, v = np.array(pp.initial.q, float), np.zeros(5)
    truth_model(pp).mass_bias(q, v)
    desc = truth_description(scn)
    rp = RobotPlant(desc, 0.001, 1)
    q0, v0 = initial_state(rp.model, scn.get('initial') or {})
    rp.reset(q0, v0)
    rp.advance(np.zeros(rp.model.B.shape[1]), np.zeros(len(rp.model.joint_v)), 5)
    from auvms_sim.model import kernel as Kn
    Kn.forward_dynamics(rp.q, rp.v, rp.thrust, rp.joint_torque, rp.kernel.K, rp.kernel.added, np.empty(rp.model.nv))
    for task, qq, vv in ((truth_model(pp), q, v), (TaskModel(controller_model(desc), 'fast'), q0, v0)):
        task.evaluate(qq, vv, with_mdot=False)
        task.mass_bias(qq, vv)


if __name__ == '__main__':
    {'law': law, 'plant': plant}[sys.argv[1]]()
