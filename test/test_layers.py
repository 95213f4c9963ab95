"""The layers never cross: the lower package (auvms_sim: model, plant, wire formats, topics, bags, its nodes) never
imports the upper one (auvms_control: the law, the planner, the tools), and the core (dynamics, law, estimator,
allocation, trajectory, parameters, bag I/O) imports no rclpy. Checked on the source (every import statement,
function-level ones included) and by importing the core with rclpy made unimportable."""
import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CORE = ('auvms_sim.params', 'auvms_sim.model', 'auvms_sim.fastdyn', 'auvms_sim.actuators', 'auvms_sim.sensors',
        'auvms_sim.plant', 'auvms_sim.bag', 'auvms_sim.topics', 'auvms_sim.latency', 'auvms_sim.errors',
        'auvms_sim.robot.description', 'auvms_sim.robot.dynamics', 'auvms_sim.robot.kernel',
        'auvms_control.controller', 'auvms_control.estimator', 'auvms_control.allocation',
        'auvms_control.task_model', 'auvms_control.fastlaw', 'auvms_control.trajectory', 'auvms_control.evaluate')


def _imports(path: Path):
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.lineno, node.module


def test_the_lower_package_never_imports_the_upper_one():
    bad = [f'{p.relative_to(REPO)}:{line} imports {mod}' for p in sorted((REPO / 'auvms_sim').rglob('*.py'))
           for line, mod in _imports(p) if mod.split('.')[0] == 'auvms_control']
    assert not bad, '\n'.join(bad)


def test_the_core_imports_no_rclpy():
    bad = []
    for mod in CORE:
        path = REPO / (mod.replace('.', '/') + '.py')
        bad += [f'{mod}:{line} imports {name}' for line, name in _imports(path) if name.split('.')[0] == 'rclpy']
    assert not bad, '\n'.join(bad)
    # and at run time: the core loads in a process where rclpy cannot be imported at all
    code = ('import sys\nsys.modules["rclpy"] = None\n' + ''.join(f'import {m}\n' for m in CORE)
            + 'print("ok")\n')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == 'ok', r.stderr[-2000:]
