"""The rule "the robot never reads ground truth" as a module boundary, checked on the sources.

Ground truth is what only the simulator knows: the object's true pose and velocity (the scene's
`object_pose()` and `object_velocity()`, or its qpos/qvel through the scene ids `object_qpos`,
`object_dof`, `object_body`) and the true contacts (MjData `contact`, `ncon`,
`mj_contactForce`, the supervisor's `robot_contacts`). The supervisor (graspexp/supervisor.py)
reads it. The robot's side (the robot, its kinematics, perception, the density, the planner)
neither imports the supervisor (nor the trial, nor the perception benchmark that measures
estimates against the truth) nor reads the truth itself. The trial reads it only through its
supervisor object (`self.supervisor`), to log it and to hand it to the supervisor.

Not covered: a module computing the object's qpos address by hand. Perception's model
acquisition (graspexp/vision/model.py) poses the object itself at known poses (the paper's
robot holding it before the cameras) and restores the state it saved; that is no reading of
the truth, and it uses none of the accessors above.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "graspexp"

#: The modules that must not see the truth, relative to graspexp/. (perceive.py, the
#: `graspexp perceive` command, measures perception against the truth: no module of
#: perception imports it, checked below.)
ROBOT_SIDE = sorted(
    {"robot.py", "kinematics.py", "planner.py", "density.py"}
    | {f"vision/{p.name}" for p in (PACKAGE / "vision").glob("*.py")}
)
FORBIDDEN_IMPORTS = ("graspexp.supervisor", "graspexp.trial", "graspexp.perceive")
#: The object's true state, by the scene's accessors and ids.
TRUTH = {"object_pose", "object_velocity", "object_qpos", "object_dof", "object_body"}
#: The true contacts.
CONTACTS = {"contact", "ncon", "mj_contactForce", "robot_contacts"}
#: Of those, the ones a module may also name bare (imported functions).
FUNCTIONS = {"mj_contactForce", "robot_contacts"}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(tree: ast.AST, module: str, *, package: bool = False) -> set[str]:
    """Every module (and module.name) imported anywhere in `tree` by `module` (a package's
    __init__ when `package`), relative imports resolved."""
    package_name = module if package else module.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package_name.split(".")
                up = parts[: len(parts) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)
    return out


def _names(tree: ast.AST) -> list[tuple[int, str, ast.AST]]:
    """(line, name, node) of every attribute in `tree`, and of every bare or imported name of
    the FUNCTIONS."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            out.append((node.lineno, node.attr, node))
        elif isinstance(node, ast.Name) and node.id in FUNCTIONS:
            out.append((node.lineno, node.id, node))
        elif isinstance(node, ast.ImportFrom):
            names = (a.name for a in node.names if a.name in FUNCTIONS)
            out.extend((node.lineno, name, node) for name in names)
    return sorted(out, key=lambda item: item[0])


def truth_violations(
    source: str, module: str, *, package: bool = False, contacts_allowed: bool = False
) -> list[str]:
    """Where a robot-side module's source imports the supervisor's side or reads the truth."""
    tree = ast.parse(source)
    found = [
        f"imports {name}"
        for name in sorted(_imports(tree, module, package=package))
        if any(name == f or name.startswith(f + ".") for f in FORBIDDEN_IMPORTS)
    ]
    forbidden = TRUTH if contacts_allowed else TRUTH | CONTACTS
    found += [f"line {line}: reads {name}" for line, name, _ in _names(tree) if name in forbidden]
    return found


def _is_self_supervisor(node: ast.AST) -> bool:
    return (
        isinstance(node, ast.Attribute)
        and node.attr == "supervisor"
        and isinstance(node.value, ast.Name)
        and node.value.id == "self"
    )


def trial_violations(source: str) -> list[str]:
    """Where the trial's source reads the truth other than through `self.supervisor`."""
    tree = ast.parse(source)
    found = []
    for line, name, node in _names(tree):
        if name in CONTACTS:
            found.append(f"line {line}: reads {name}")
        elif name in TRUTH and not (
            isinstance(node, ast.Attribute) and _is_self_supervisor(node.value)
        ):
            found.append(f"line {line}: reads {name} other than through self.supervisor")
    return found


@pytest.mark.parametrize("relative", ROBOT_SIDE)
def test_the_robot_side_neither_imports_the_supervisor_nor_reads_the_truth(relative):
    path = PACKAGE / relative
    # The planner checks contacts of its own MjData (its world: the object at its estimated
    # pose); that it has no other is checked below.
    found = truth_violations(
        path.read_text(),
        _module_name(path),
        package=path.name == "__init__.py",
        contacts_allowed=relative == "planner.py",
    )
    assert found == [], f"graspexp/{relative}: {found}"


def test_the_planner_checks_contacts_only_in_its_own_world():
    """Every MjData the planner holds is one it made itself (`mujoco.MjData(model)`): the
    contacts it reads are of its own world, never of the simulation."""
    tree = ast.parse((PACKAGE / "planner.py").read_text())
    made = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Attribute) and t.attr == "data" for t in node.targets
        ):
            made.append(ast.unparse(node.value))
    assert made and all(v.startswith("mujoco.MjData(") for v in made), made


def test_the_trial_reads_the_truth_only_through_its_supervisor():
    found = trial_violations((PACKAGE / "trial.py").read_text())
    assert found == [], f"graspexp/trial.py: {found}"


def test_the_checks_find_every_kind_of_violation():
    """The checks themselves: each kind of violation in a made-up source is found."""
    module = "graspexp.vision.fake"
    cases = {
        "import graspexp.supervisor": "imports graspexp.supervisor",
        "from graspexp.supervisor import Supervisor": "imports graspexp.supervisor",
        "from graspexp import supervisor": "imports graspexp.supervisor",
        "from .. import supervisor": "imports graspexp.supervisor",
        "from graspexp.trial import GraspTrials": "imports graspexp.trial",
        "from .. import perceive": "imports graspexp.perceive",
        "pose = scene.object_pose()": "reads object_pose",
        "v = self.scene.object_velocity()": "reads object_velocity",
        "v = d.qvel[ids.object_dof]": "reads object_dof",
        "q = d.qpos[scene.ids.object_qpos : scene.ids.object_qpos + 7]": "reads object_qpos",
        "p = d.xpos[ids.object_body]": "reads object_body",
        "n = data.ncon": "reads ncon",
        "c = data.contact[0]": "reads contact",
        "mujoco.mj_contactForce(m, d, 0, f)": "reads mj_contactForce",
        "from mujoco import mj_contactForce": "reads mj_contactForce",
        "hits = robot_contacts(scene)": "reads robot_contacts",
    }
    for source, what in cases.items():
        found = truth_violations(source, module)
        assert any(what in f for f in found), (source, found)
    assert truth_violations("n = data.ncon", module, contacts_allowed=True) == []
    assert (
        truth_violations("q = d.qpos[ids.arm_qpos]\nself.planner.set_object_pose(p)", module) == []
    )
    assert trial_violations("p = self.supervisor.object_pose()") == []
    for source in (
        "p = self.scene.object_pose()",
        "p = supervisor.object_pose()",
        "c = robot_contacts(self.scene)",
        "v = self.scene.data.qvel[self.scene.ids.object_dof]",
    ):
        assert trial_violations(source), source


def _graph() -> dict[str, set[str]]:
    """graspexp module -> the graspexp modules it imports anywhere (in functions too; not the
    imports under `if TYPE_CHECKING:`, which never run)."""
    paths = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in paths.items():
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                node.body = []
        imported = _imports(tree, name, package=path.name == "__init__.py")
        graph[name] = {m for m in imported if m in paths and m != name}
    return graph


def test_no_import_cycle_between_graspexp_modules():
    graph = _graph()
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(name: str, path: list[str]) -> None:
        state[name] = 1
        for dep in sorted(graph[name]):
            if state.get(dep) == 1:
                cycle = [*path[path.index(dep) :], dep]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if dep not in state:
                visit(dep, [*path, dep])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])


def test_no_resting_pose_prior_on_the_perception_path():
    """Perception works from the images and the visual model alone: no module of vision/
    imports the mesh's resting poses (graspexp/stable_poses.py), and importing perception and
    the trial (which runs it) does not load them."""
    import subprocess
    import sys

    for rel in (f"vision/{p.name}" for p in (PACKAGE / "vision").glob("*.py")):
        tree = ast.parse((PACKAGE / rel).read_text())
        names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names} | {
            n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module
        }
        assert "graspexp.stable_poses" not in names, rel
    code = (
        "import sys, graspexp.vision.perception, graspexp.trial; "
        "sys.exit('graspexp.stable_poses' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=PACKAGE.parent, timeout=120)
    assert done.returncode == 0
