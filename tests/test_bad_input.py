"""Bad input: a clear, typed error from the library and one line with exit code 2 from the CLI."""
from __future__ import annotations

import control
from pathlib import Path
import pytest

import qftopt as qft
from qftopt.cli import main
from qftopt.exceptions import InputError


@pytest.mark.parametrize("expr, degrees", [("k*(s+1)**2/(s+a)", "numerator degree 2 > denominator degree 1"),
                                           ("k*s**3/(s**2+a)", "numerator degree 3 > denominator degree 2")])
def test_improper_expression_plant_is_an_input_error_naming_the_degrees(expr, degrees):
    with pytest.raises(InputError, match="improper") as exc:
        qft.UncertainPlant.from_expression(expr, {"k": (1, 2), "a": (1, 3)})
    assert degrees in str(exc.value)
    qft.UncertainPlant.from_expression("k*(s+1)/(s+a)", {"k": (1, 2), "a": (1, 3)})     # biproper is fine


def test_improper_transfer_function_plant_is_an_input_error():
    with pytest.raises(InputError, match="numerator degree 2 > denominator degree 1"):
        qft.UncertainPlant.from_transfer_function(control.tf([1, 2, 1], [1, 3]))


def test_cli_improper_plant_exits_2_with_one_line(tmp_path, capsys):
    f = tmp_path / "improper.toml"
    f.write_text('[plant]\nexpression = "k*(s+1)**2/(s+a)"\nparameters = { k = [1, 2], a = [1, 3] }\n'
                 '[design]\nfrequencies = [1, 10]\n[[specs]]\nkind = "robust_stability"\nbound = 1.2\n')
    for cmd in ("bounds", "design"):
        assert main([cmd, str(f)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "improper" in err[0] and "numerator degree 2" in err[0]
    assert not list(tmp_path.glob("*.json")) and not list(tmp_path.glob("*.png"))


def test_version_and_python_m(capsys):
    import subprocess
    import sys

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"qftopt {qft.__version__}"
    out = subprocess.run([sys.executable, "-m", "qftopt", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"qftopt {qft.__version__}"


def test_design_exit_codes_distinguish_bad_input_from_a_failed_design(tmp_path, capsys):
    """2: specs proven infeasible before any solve (here: |T| -> 1 at DC with an integrator, bound 0.5);
    1: a design that was searched for and not found (operating points, 1/2 with an integrator)."""
    proven = tmp_path / "proven.toml"
    proven.write_text('[plant]\nexpression = "k/(s*(s+2))"\nparameters = { k = [1, 4] }\n[design]\n'
                      'frequencies = [0.5, 2, 10]\n[[specs]]\nkind = "robust_stability"\nbound = 0.5\n'
                      '[controller]\nzeros = 1\npoles = 1\n')
    assert main(["design", str(proven)]) == 2
    assert "omega -> 0" in capsys.readouterr().err
    src = (Path(__file__).resolve().parent.parent / "examples" / "operating_points.toml").read_text()
    failing = tmp_path / "failing.toml"
    failing.write_text(src.replace("zeros = 2\npoles = 3\nintegrators = 1", "zeros = 1\npoles = 2\nintegrators = 1"))
    out = tmp_path / "f.json"
    assert main(["design", str(failing), "--json", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("qftopt: design failed: no feasible 1/2+1i controller")
    import json

    assert json.loads(out.read_text())["success"] is False          # a failed run's JSON says so
