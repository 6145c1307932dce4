"""The package as a user installs it: one import name, no side effects, one declaration per command."""

import dataclasses
import importlib.metadata
import os
import subprocess
import sys

import pytest

from pushgrasp import config

COMMANDS = {
    "pushgrasp.collect.cli": "CollectConfig",
    "pushgrasp.learn.train": "TrainConfig",
    "pushgrasp.learn.reproduce": "Sweep",
    "pushgrasp.evaluate.cli": "EvalConfig",
    "pushgrasp.evaluate.mixes": "MixesConfig",
    "pushgrasp.assets.build": "BuildConfig",
}


def test_one_top_level_name():
    assert importlib.metadata.distribution("pushgrasp").read_text("top_level.txt").split() == ["pushgrasp"]


def test_importing_changes_no_environment_and_loads_no_mujoco():
    """The commands set MUJOCO_GL in main, so importing them must not load mujoco first."""
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = ("import os, sys\n" + "".join(f"import {m}\n" for m in COMMANDS) +
            "print('MUJOCO_GL' in os.environ, 'mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def _flags(cls, prefix=""):
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(f.type) or (isinstance(f.type, str) and f.type.endswith("Params")):
            yield from _flags(f.default.__class__, prefix=f"{prefix}{f.name}-")
        elif not f.metadata.get("positional"):
            yield "--" + prefix + f.name.replace("_", "-")


@pytest.mark.parametrize("module", COMMANDS)
def test_every_config_field_is_a_documented_flag(module):
    import importlib

    mod = importlib.import_module(module)
    cls = getattr(mod, COMMANDS[module])
    p = config.parser(cls, prog="x", description="")
    known = {o for a in p._actions for o in a.option_strings}
    docs = config.field_docs(cls)
    for flag in _flags(cls):
        assert flag in known, flag
    for f in dataclasses.fields(cls):
        assert docs.get(f.name), f"{cls.__name__}.{f.name} has no docstring (its --help)"


def test_flags_build_the_dataclass():
    from pushgrasp.assets.build import BuildConfig
    from pushgrasp.learn.train import TrainConfig

    p = config.parser(TrainConfig, prog="train-mtl", description="")
    cfg = config.build(TrainConfig, p.parse_args(["--data", "a", "b", "--out", "r", "--n-grasp", "4", "--momentum", "0.5",
                                                  "--no-head-norm", "--augment"]))
    assert cfg.data == ("a", "b") and cfg.momentum == 0.5 and cfg.head_norm is False and cfg.augment
    assert config.build(TrainConfig, p.parse_args(["--data", "a", "--out", "r", "--n-poke", "2"])).head_norm is True  # the recipe
    p = config.parser(BuildConfig, prog="build-assets", description="")
    cfg = config.build(BuildConfig, p.parse_args(["--source", "procedural", "--out", "o", "--coacd-threshold", "0.1"]))
    assert cfg.coacd.threshold == 0.1 and cfg.coacd.max_convex_hull == BuildConfig.__dataclass_fields__[
        "coacd"].default.max_convex_hull


def test_comma_separated_tuple():
    from pushgrasp.evaluate.cli import EvalConfig

    p = config.parser(EvalConfig, prog="evaluate-in-sim", description="")
    assert config.build(EvalConfig, p.parse_args(["--checkpoint", "c", "--baselines", "heuristic,random"])
                        ).baselines == ("heuristic", "random")
    assert config.build(EvalConfig, p.parse_args(["--checkpoint", "c", "--baselines", ""])).baselines == ()
    assert config.build(EvalConfig, p.parse_args(["--checkpoint", "c"])).baselines == ("random", "heuristic")
    with pytest.raises(ValueError, match="unknown baseline.*'best'.*choose from random, heuristic"):
        EvalConfig(checkpoint="c", baselines=("best",))


def test_the_readmes_random_agent_runs(capsys):
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = readme.split("## Environments", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    exec(compile(code, "README.md", "exec"), {})
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 10 and all(line.split()[2] in ("0.0", "1.0") for line in lines)


LAYERS = {  # what each layer may import of pushgrasp (besides the root's config, backends and headless)
    "assets": {"assets"},
    "envs": {"assets", "envs"},
    "dataset": {"dataset"},
    "episodes": {"assets", "envs", "dataset", "episodes"},
    "collect": {"assets", "envs", "dataset", "episodes", "collect"},
    "learn": {"assets", "envs", "dataset", "episodes", "learn"},
    "evaluate": {"assets", "envs", "dataset", "episodes", "learn", "evaluate"},
}


@pytest.mark.parametrize("layer", LAYERS)
def test_each_layer_imports_only_what_lies_above_it(layer):
    """The model policies are reached through the registry by name, never by an import."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    for path in sorted((root / layer).glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.module else []
            for name in names:
                parts = name.split(".")
                if parts[0] == "pushgrasp" and len(parts) > 1 and parts[1] not in ("config", "backends"):
                    assert parts[1] in LAYERS[layer], f"{path.name} imports {name}"


def test_ray_backend_without_ray_installed_is_named(monkeypatch):
    import sys

    from pushgrasp.backends import check

    monkeypatch.setitem(sys.modules, "ray", None)  # as on the core install, without the cluster extra
    with pytest.raises(ValueError, match=r"pip install 'pushgrasp\[cluster\]'"):
        check("ray", None)
    check("local", None)
