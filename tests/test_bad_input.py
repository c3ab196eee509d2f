"""Bad input: a clear, typed error from the library and one line with exit code 2 from the CLI."""
from __future__ import annotations

import control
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
