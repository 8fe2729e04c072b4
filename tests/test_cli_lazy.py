"""The CLI stays light: building the parser and listing methods import no torch, no models."""

from __future__ import annotations

import json
import subprocess
import sys

CHECK = """
import json, sys
import cartbench.cli.main as m
m.build_parser()
{extra}
print(json.dumps(sorted(k for k in sys.modules if k == "torch" or k.startswith("baselines."))))
"""


def _loaded(extra: str = "") -> list[str]:
    out = subprocess.run([sys.executable, "-c", CHECK.format(extra=extra)], check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_build_parser_imports_no_torch_and_no_method():
    assert _loaded() == []


def test_build_parser_imports_no_drawing_or_simulation_library():
    code = ("import json, sys\nimport cartbench.cli.main as m\nm.build_parser()\n"
            "print(json.dumps(sorted({k.split('.')[0] for k in sys.modules} & {'matplotlib', "
            "'pybullet', 'trimesh', 'h5py', 'numpy', 'pandas'})))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout
    assert json.loads(out.strip().splitlines()[-1]) == []


def test_methods_command_imports_no_method(capsys):
    loaded = _loaded("m.main(['methods'])")
    assert loaded == []


def test_methods_output(capsys):
    from cartbench.cli.main import main

    assert main(["methods"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["method", "input", "learns", "labels", "summary"]
    rows = {line.split()[0]: line.split()[1:4] for line in lines[1:]}
    assert rows["oracle"] == ["single", "no", "oracle"]
    assert rows["noisy-oracle"] == ["single", "no", "oracle"]
    assert rows["geometric"] == ["single", "no", "-"]
    assert main(["methods", "--json"]) == 0
    listed = {m["name"]: m for m in json.loads(capsys.readouterr().out)}
    assert listed["geometric"]["target"] == "baselines.geometric.method:GeometricMethod"
    assert listed["oracle"]["needs_labels"] is True


def test_python_dash_m_runs_the_same_cli():
    done = subprocess.run([sys.executable, "-m", "cartbench", "--version"], capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().startswith("cartbench")
