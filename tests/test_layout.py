"""Cross-cutting: the tests mirror the packages (docs/design.md, "Tests"). Every module of softrigid
has ``tests/<package>/test_<module>.py``, or a row of ``COVERED_BY`` naming the suite that checks
it and why; every test file mirrors a module, is the suite of a ``COVERED_BY`` row, or is a
cross-cutting suite of ``CROSS_CUTTING`` that says so in its first line. A new module without
tests, a module renamed while its tests kept the old name, or a row naming what is gone fails here.
"""

from __future__ import annotations

import ast
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"
PACKAGES = ("envs", "controllers", "hardware", "experiments")

# Suites that check many modules at once, and what they check across them. Each says
# "Cross-cutting" in its first line.
CROSS_CUTTING = {
    "test_layout.py": "this file: every module has its tests",
    "test_lint.py": "ruff lint and format over the whole tree",
    "test_install.py": "the wheel, its package data, the lazy registration, the shipped kernels",
    "test_slow.py": "the long variants of several suites (pytest -m slow)",
    "envs/test_envs.py": "the Gymnasium contract of every env id (and the envs package itself)",
    "envs/test_parity.py": "compiled kernels = NumPy twin = MultibodyModel, every robot x coupling",
    "envs/test_env_bad_input.py": "the simulated envs' refusals, one table per surface",
    "hardware/test_faults.py": "every injected fault through the real SDK: emulator, bus, env",
    "hardware/test_hardware_bad_input.py": "the hardware layer's refusals and broken links",
    "experiments/test_cli_bad_input.py": "every command's refusals: exit 2, one line",
    "experiments/test_exit_statuses.py": "every command and python -m entry point: 2, 1, 130",
    "experiments/test_train_bad_input.py": "train's refusals before a file is written",
    "experiments/test_sweep_bad_input.py": "sweep files' refusals",
    "experiments/test_identify_bad_input.py": "identify's refusals, the command's and the library's",
}

# Modules with no test_<module>.py of their own: the suite that checks them (under tests/) and why
# it is that suite.
COVERED_BY = {
    # a package's own module: what it exports is what every suite imports
    "controllers/__init__.py": ("controllers/test_policy.py", "re-exports; each class's suite"),
    "hardware/__init__.py": ("hardware/test_hardware_env.py", "re-exports; the env registers"),
    "experiments/__init__.py": ("experiments/test_cli.py", "an empty package marker"),
    "experiments/commands/__init__.py": ("experiments/test_cli.py", "the registry: `SUBCOMMANDS`"),
    # python -m entry points: one line each, through cli.run_module
    "experiments/__main__.py": ("experiments/test_exit_statuses.py", "a python -m entry point"),
    "experiments/reproduce/__main__.py": ("experiments/test_exit_statuses.py", "python -m"),
    "experiments/sweep/__main__.py": ("experiments/test_exit_statuses.py", "python -m"),
    "hardware/emulator/__main__.py": ("experiments/test_exit_statuses.py", "python -m"),
    # the envs' inner layers: reached only through an env or the model, checked by the suites
    # that compare them
    "envs/_kernels.py": ("envs/test_parity.py", "compiled code, equal to its NumPy twin"),
    "envs/step_contract.py": ("envs/test_parity.py", "the fused step keeps the contract"),
    "envs/kernel_cache.py": ("test_install.py", "the kernels shipped in the wheel"),
    "envs/env_spec.py": ("envs/test_envs.py", "each id's spec, its view: `unwrapped`"),
    "envs/single_env.py": ("envs/test_envs.py", "every id's single env: `check_env`"),
    "envs/episode.py": ("envs/test_envs.py", "reset's start and target: `options=`"),
    "envs/finger.py": ("envs/test_envs.py", "through the contract: `softrigid/Finger-v0`"),
    "envs/robot_params.py": ("envs/test_multibody.py", "each robot built: `robot_params`"),
    # the SB3 agent as a policy: trained agents are what it wraps
    "controllers/sb3_agent.py": ("experiments/test_agents.py", "the committed agents load"),
    # the hardware layer: its suites are named for what they drive (tests/hardware/)
    "hardware/env.py": ("hardware/test_hardware_env.py", "test_env.py would read as envs/"),
    "hardware/config.py": ("hardware/test_hardware_bad_input.py", "`TestbedHardware-v0` refusals"),
    "hardware/calibration.py": ("hardware/test_hardware_env.py", "the file and its units"),
    "hardware/bus.py": ("hardware/test_hardware_env.py", "`TestbedBus` under the env"),
    "hardware/calibration_procedure.py": ("hardware/test_hardware_env.py", "on an emulator"),
    "hardware/control_table.py": ("hardware/test_emulator.py", "the registers, byte-checked"),
    "hardware/protocol.py": ("hardware/test_emulator.py", "the packets, against the e-Manual"),
    "hardware/safety.py": ("hardware/test_signals.py", "torque off on each stop signal"),
    "hardware/trial_log.py": ("experiments/test_identify.py", "the reader, where identify reads"),
    "hardware/emulator/emulator.py": ("hardware/test_emulator.py", "composes the parts below"),
    "hardware/emulator/bus_ids.py": ("hardware/test_emulator.py", "a bus of any ids"),
    "hardware/emulator/devices.py": ("hardware/test_emulator.py", "its registers: `emu.device`"),
    "hardware/emulator/handlers.py": ("hardware/test_emulator.py", "via `PacketHandler`"),
    "hardware/emulator/transport.py": ("hardware/test_emulator.py", "bytes through a `pty`"),
    "hardware/emulator/faults.py": ("hardware/test_faults.py", "each fault an `Emulator` injects"),
    "hardware/emulator/physics.py": ("hardware/test_emulator_effects.py", "the `Emulator` plant"),
    "hardware/emulator/servo_life.py": ("hardware/test_faults.py", "its trip: `watchdog`"),
    # experiments: each command through the console script, as a user runs it
    "experiments/checks.py": ("experiments/test_cli_bad_input.py", "what every command refuses"),
    "experiments/commands/common.py": ("experiments/test_cli_bad_input.py", "the shared options"),
    "experiments/commands/list_envs.py": ("experiments/test_cli.py", "softrigid list"),
    "experiments/commands/calibrate.py": ("experiments/test_cli_bad_input.py", "a tty-only walk"),
    "experiments/commands/collect.py": ("experiments/test_collect.py", "softrigid collect"),
    "experiments/commands/identify.py": ("experiments/test_identify.py", "softrigid identify"),
    "experiments/commands/train.py": ("experiments/test_train.py", "softrigid train"),
    "experiments/commands/reproduce.py": ("experiments/test_reproduce.py", "softrigid reproduce"),
    "experiments/commands/sweep.py": ("experiments/test_sweep.py", "softrigid sweep"),
    "experiments/claims.py": ("experiments/test_reproduce.py", "each claim judged either side"),
    "experiments/rl_wrappers.py": ("experiments/test_train.py", "the wrappers train uses"),
    "experiments/strict_yaml.py": ("experiments/test_sweep_bad_input.py", "sweep files' YAML"),
    # reproduce/ and sweep/: each subpackage's suite runs its parts together (a part's numbers
    # are checked against the project's own functions there)
    **{
        f"experiments/reproduce/{part}.py": (
            "experiments/test_reproduce.py",
            "its claims: `summary.md`",
        )
        for part in (
            "common",
            "disturbance",
            "finger",
            "flipper",
            "force",
            "hil",
            "identification",
            "rl",
            "runner",
            "settings",
            "stability",
        )
    },
    **{
        f"experiments/sweep/{part}.py": ("experiments/test_sweep.py", "one stage of a sweep")
        for part in ("engine", "plots", "results", "spec", "trial")
    },
}


def modules() -> list[str]:
    """Every module of the four packages, as a path from the repository root."""
    return sorted(
        str(p.relative_to(ROOT))
        for pkg in PACKAGES
        for p in (ROOT / pkg).rglob("*.py")
        if "_root" not in p.parts  # envs/_root is the top package softrigid: test_install.py
    )


def mirror(module: str) -> str:
    """The mirror of a module, from tests/: ``envs/coupling.py`` -> ``envs/test_coupling.py``; a
    subpackage's module ``experiments/sweep/spec.py`` -> ``experiments/test_sweep_spec.py`` (test
    files need distinct names); a package's ``__init__.py`` -> ``test_<package>.py``."""
    pkg, *inner, stem = pathlib.PurePosixPath(module).with_suffix("").parts
    name = "_".join([*inner, stem] if stem != "__init__" else inner or [pkg])
    return f"{pkg}/test_{name}.py"


def suite_files() -> list[str]:
    """Every test file, as a path from tests/."""
    return sorted(str(p.relative_to(TESTS)) for p in TESTS.rglob("test_*.py"))


def names_of(module: str) -> tuple[set[str], set[str]]:
    """What a suite may name to show it checks ``module``: in its code, the module's public names
    (``__all__``, its public functions and classes); in its strings, its import path or file path,
    the command it declares (``"list"``), a subpackage's part by its name (``"finger"``)."""
    path = pathlib.PurePosixPath(module)
    parts = path.with_suffix("").parts
    dotted = ".".join(("softrigid", *(p for p in parts if p not in ("__init__", "__main__"))))
    code: set[str] = set()
    strings = {dotted, str(path)}
    tree = ast.parse((ROOT / module).read_text())
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
            code.add(node.name)
        if isinstance(node, ast.Assign) and any(
            getattr(t, "id", "") == "__all__" for t in node.targets
        ):
            code |= set(ast.literal_eval(node.value))
    if len(parts) > 2 and parts[-1] not in ("__init__", "__main__"):
        strings.add(parts[-1])  # reproduce --only finger
    command = re.search(r"``softrigid (\w+)", ast.get_docstring(tree) or "")
    if "commands" in parts and command:
        strings.add(command.group(1))
    code -= {"add_arguments", "run", "main"}  # every command module has them
    return code, strings


def mentions(suite: str, module: str, why: str = "") -> bool:
    """Whether ``suite`` names something of ``module`` (a name in its code, or the module's path or
    command in a string), or holds the route a row's ``why`` names in backticks (a suite that
    reaches the module only through another: `softrigid reproduce`)."""
    source = (TESTS / suite).read_text()
    tree = ast.parse(source)
    identifiers: set[str] = set()
    texts: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            identifiers.add(node.id)
        elif isinstance(node, ast.Attribute):
            identifiers.add(node.attr)
        elif isinstance(node, ast.ImportFrom):
            identifiers |= {a.name for a in node.names}
            texts.append(node.module or "")
        elif isinstance(node, ast.Import):
            texts.extend(a.name for a in node.names)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            texts.append(node.value)
    code, strings = names_of(module)
    word = r"(?<![\w/.]){}(?![\w/])"
    in_strings = any(re.search(word.format(re.escape(s)), x) for s in strings for x in texts)
    routes = re.findall(r"`([^`]+)`", why)
    return bool(code & identifiers) or in_strings or any(r in source for r in routes)


def test_every_module_has_its_tests():
    missing = [
        f"{m}: no tests/{mirror(m)} and no row in COVERED_BY"
        for m in modules()
        if not (TESTS / mirror(m)).is_file() and m not in COVERED_BY
    ]
    assert not missing, "\n".join(missing)


def test_every_test_file_mirrors_a_module_or_is_a_named_suite():
    mirrors = {mirror(m) for m in modules()}
    suites = {suite for suite, _ in COVERED_BY.values()} | set(CROSS_CUTTING)
    stray = [t for t in suite_files() if t not in mirrors and t not in suites]
    assert not stray, f"name these for the module they check, or add a row: {stray}"


@pytest.mark.parametrize("module", sorted(COVERED_BY))
def test_each_row_names_a_module_without_a_mirror_and_a_suite_that_checks_it(module):
    suite, why = COVERED_BY[module]
    assert (ROOT / module).is_file(), f"{module} is gone: remove its row"
    assert not (TESTS / mirror(module)).is_file(), f"{module} has tests/{mirror(module)} now"
    assert (TESTS / suite).is_file(), f"{module}: no suite tests/{suite}"
    assert why.strip(), f"{module}: say why {suite} is its suite"
    assert mentions(suite, module, why), f"tests/{suite} names nothing of {module}"


@pytest.mark.parametrize("module", [m for m in modules() if (TESTS / mirror(m)).is_file()])
def test_each_mirror_names_its_module(module):
    """A test file named for a module and checking another (a rename kept the old name) fails."""
    assert mentions(mirror(module), module), f"tests/{mirror(module)} names nothing of {module}"


@pytest.mark.parametrize("suite", sorted(CROSS_CUTTING))
def test_a_cross_cutting_suite_says_so_in_its_first_line(suite):
    path = TESTS / suite
    assert path.is_file(), f"tests/{suite} is gone: remove its row"
    first = (ast.get_docstring(ast.parse(path.read_text())) or "").splitlines()[:1]
    says = bool(first) and "cross-cutting" in first[0].lower()
    assert says, f'tests/{suite}: start its docstring with "Cross-cutting: ..."'


def test_the_mirror_rule():
    assert mirror("envs/coupling.py") == "envs/test_coupling.py"
    assert mirror("experiments/sweep/spec.py") == "experiments/test_sweep_spec.py"
    assert mirror("experiments/sweep/__init__.py") == "experiments/test_sweep.py"
    assert mirror("envs/__init__.py") == "envs/test_envs.py"
