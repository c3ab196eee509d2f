"""Bad input: a clear, typed error from the library and one line with exit code 2 from the CLI."""
from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path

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


def test_plant_singular_at_a_box_corner_is_built_and_its_evaluation_names_the_sample():
    # -1/(k-1) has no rational model at k = 1 (the low corner): construction must not crash on it
    # (the properness check skips that point), and evaluating there names the sample
    plant = qft.UncertainPlant.from_expression("-(((k - 1))**-1)", {"k": (1, 3)})
    import numpy as np
    with pytest.raises(InputError, match=r"not finite at omega=1 rad/s for sample 0 \(k=1\)"):
        plant.frequency_response(np.array([1.0]), plant.sample("grid", points=3))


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
    src = qft.examples.path("operating_points").read_text()
    failing = tmp_path / "failing.toml"
    failing.write_text(src.replace("zeros = 2\npoles = 3\nintegrators = 1", "zeros = 1\npoles = 2\nintegrators = 1"))
    out = tmp_path / "f.json"
    assert main(["design", str(failing), "--json", str(out)]) == 1
    err = capsys.readouterr().err.rstrip().splitlines()
    assert err[0].startswith("qftopt: design failed: no feasible 1/2+1i controller") and len(err[0]) < _FIRST_LINE
    assert all(d.startswith("  ") for d in err[1:])             # the details after the first line
    import json

    assert json.loads(out.read_text())["success"] is False          # a failed run's JSON says so


#: the first line of an error (what failed, in one sentence) is shorter than this; the details follow
_FIRST_LINE = 200
_PLANT = '[plant]\nexpression = "k/(s*(s+2))"\nparameters = { k = [1, 4] }\n'
_RS = '[[specs]]\nkind = "robust_stability"\nbound = 1.3\n'
#: (case, problem file text, substrings the one-line message must contain)
CATALOGUE = [
    ("malformed TOML", '[plant\nexpression = "k"\n', ["TOML syntax error", "line 1"]),
    ("unknown spec kind", _PLANT + '[design]\nfrequencies = [1]\n[[specs]]\nkind = "robust_stabilty"\nbound = 1.3\n',
     ["specs[0]", "unknown spec kind 'robust_stabilty'", "did you mean 'robust_stability'"]),
    ("unknown key", _PLANT + '[design]\nfrequencies = [1]\n[[specs]]\nkind = "robust_stability"\nbund = 1.3\n',
     ["unknown key 'bund'", "did you mean 'bound'"]),
    ("unsafe expression", '[plant]\nexpression = "__import__(\'os\').system(\'ls\')"\nparameters = { k = [1, 4] }\n'
     '[design]\nfrequencies = [1]\n' + _RS, ["[plant] expression", "not allowed"]),
    ("unknown name", '[plant]\nexpression = "k/(s*(s+q))"\nparameters = { k = [1, 4] }\n[design]\nfrequencies = [1]\n'
     + _RS, ["name 'q'", "declared parameters: k"]),
    ("empty frequencies", _PLANT + '[design]\nfrequencies = []\n' + _RS, ["[design] frequencies", "empty"]),
    ("non-positive frequency", _PLANT + '[design]\nfrequencies = [0, 1]\n' + _RS, ["frequencies[0]", "positive"]),
    ("inverted box", '[plant]\nexpression = "k/(s*(s+2))"\nparameters = { k = [4, 1] }\n[design]\nfrequencies = [1]\n'
     + _RS, ["parameters.k", "lower bound 4 is greater than upper bound 1"]),
    ("NaN parameter", '[plant]\nexpression = "k/(s*(s+2))"\nparameters = { k = [1, nan] }\n[design]\nfrequencies = [1]\n'
     + _RS, ["parameters.k", "finite"]),
    ("lower tracking above upper", _PLANT + '[design]\nfrequencies = [1, 10]\n[[specs]]\nkind = "tracking"\n'
     'lower = [1.2, 1.0]\nupper = [1.1, 1.1]\nfrequencies = [1, 10]\n', ["specs[0] (tracking)", "omega=1 rad/s"]),
    ("band outside the design frequencies", _PLANT + '[design]\nfrequencies = [1, 10]\n[[specs]]\nkind = "sensitivity"\n'
     'bound = 0.5\nfrequencies = [100]\n', ["specs[0] (sensitivity)", "100 rad/s is not one of the [design] frequencies"]),
    ("improper plant", '[plant]\nexpression = "k*(s+1)**2/(s+a)"\nparameters = { k = [1, 2], a = [1, 3] }\n'
     '[design]\nfrequencies = [1, 10]\n' + _RS, ["improper", "numerator degree 2 > denominator degree 1"]),
]


@pytest.mark.parametrize("case, text, needles", CATALOGUE, ids=[c[0] for c in CATALOGUE])
def test_bad_input_catalogue(case, text, needles, tmp_path, capsys):
    """Each case: a typed InputError from the library, one line and exit code 2 from the CLI, naming what
    is wrong, and no output file."""
    f = tmp_path / "p.toml"
    f.write_text(text)
    with pytest.raises(InputError):
        qft.load_problem(f)
    out = tmp_path / "out.json"
    assert main(["design", str(f), "--json", str(out)]) == 2
    err = capsys.readouterr().err.rstrip().splitlines()
    assert err[0].startswith("qftopt: error: ") and len(err[0]) < _FIRST_LINE, err
    assert all(d.startswith("  ") for d in err[1:]), err            # details follow, indented
    for n in needles:
        assert n in err[0], (case, n, err[0])
    assert not out.exists()


def test_missing_dask_is_a_one_line_input_error(tmp_path, capsys, monkeypatch):
    import sys

    f = tmp_path / "p.toml"
    f.write_text(_PLANT + '[design]\nfrequencies = [0.5, 2, 10]\n' + _RS)
    monkeypatch.setitem(sys.modules, "distributed", None)          # import distributed -> ImportError
    assert main(["sweep", str(f), "--orders", "1/1", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'qftopt[dask]'" in err[0]


def test_spec_infeasible_at_one_frequency_names_it_from_library_and_cli(tmp_path, capsys):
    """|T| <= 0.4 with |S| <= 0.5 at 1 rad/s: |S| + |T| >= 1, so no loop value works there (and only there)."""
    plant = qft.UncertainPlant.from_expression("k/((s+1)*(s+2))", {"k": (1, 4)})
    ts = qft.TemplateSet.from_plant(plant, [0.5, 1.0, 10.0], points=5)
    specs = [qft.RobustStability(0.4), qft.Sensitivity(0.5, omega=[1.0])]
    with pytest.raises(qft.InfeasibleSpecError, match=r"omega=1 rad/s") as exc:
        qft.compute_bounds(ts, specs)
    assert exc.value.omega == 1.0 and [s.split(":")[0] for s in exc.value.specs] == ["robust_stability", "sensitivity"]
    res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1), raise_on_failure=False)
    assert res.status is qft.Status.INFEASIBLE and res.n_solves == 0 and "omega=1 rad/s" in res.message
    f = tmp_path / "p.toml"
    f.write_text('[plant]\nexpression = "k/((s+1)*(s+2))"\nparameters = { k = [1, 4] }\n[design]\n'
                 'frequencies = [0.5, 1, 10]\n[[specs]]\nkind = "robust_stability"\nbound = 0.4\n[[specs]]\n'
                 'kind = "sensitivity"\nbound = 0.5\nfrequencies = [1]\n[controller]\nzeros = 1\npoles = 1\n')
    for cmd in ("bounds", "design"):
        assert main([cmd, str(f)]) == 2
        err = capsys.readouterr().err.rstrip().splitlines()
        assert "infeasible at omega=1 rad/s" in err[0] and "sensitivity" in err[0] and len(err[0]) < _FIRST_LINE, err


_RATIONAL = '[plant]\nexpression = "k/((s+1)*(s+2))"\nparameters = { k = [1, 4] }\n'
_NMP_UNSTABLE = '[plant]\nexpression = "k*(s-1)/((s-a)*(s+1))"\nparameters = { k = [1, 2], a = [2, 3] }\n'
#: problem files that load, but that the design proves infeasible before any solve (exit 2, one line)
DESIGN_TIME = [
    ("specs infeasible at one frequency", _RATIONAL + '[design]\nfrequencies = [0.5, 1, 10]\n[[specs]]\n'
     'kind = "robust_stability"\nbound = 0.4\n[[specs]]\nkind = "sensitivity"\nbound = 0.5\nfrequencies = [1]\n'
     '[controller]\nzeros = 1\npoles = 1\n', ["infeasible at omega=1 rad/s", "robust_stability", "sensitivity"]),
    ("no controller of the class can stabilize the plant", _NMP_UNSTABLE + '[design]\nfrequencies = [0.5, 1, 5]\n'
     '[[specs]]\nkind = "robust_stability"\nbound = 1.5\n[controller]\nzeros = 2\npoles = 3\n',
     ["plant 12 (nominal, k=1.5, a=2.5)", "parity interlacing"]),
    ("no gain of the structure can stabilize the plant", '[plant]\nexpression = "k/(s**2-a)"\n'
     'parameters = { k = [1, 2], a = [1, 3] }\n[design]\nfrequencies = [0.5, 1, 5]\n[[specs]]\n'
     'kind = "robust_stability"\nbound = 1.5\n[controller]\nzeros = 0\npoles = 0\n',
     ["plant 0 (k=1, a=1)", "root-locus"]),
    ("a band-less spec violated in a limit", '[plant]\nexpression = "k/(s*(s+2))"\nparameters = { k = [1, 4] }\n'
     '[design]\nfrequencies = [0.5, 2, 10]\n[[specs]]\nkind = "robust_stability"\nbound = 0.5\n'
     '[controller]\nzeros = 1\npoles = 1\n', ["robust_stability cannot hold as omega -> 0"]),
]


@pytest.mark.parametrize("case, text, needles", DESIGN_TIME, ids=[c[0] for c in DESIGN_TIME])
def test_design_time_catalogue(case, text, needles, tmp_path, capsys):
    """Loads (no InputError), then the design proves it infeasible before any solve: a typed
    SynthesisError with an INFEASIBLE result from the library, one line and exit 2 from the CLI."""
    f = tmp_path / "p.toml"
    f.write_text(text)
    problem = qft.load_problem(f)
    c = problem.controller
    with pytest.raises(qft.SynthesisError) as exc:
        qft.synthesize(problem.templates, problem.specs, qft.ControllerStructure(c.zeros, c.poles))
    assert exc.value.result.status is qft.Status.INFEASIBLE and exc.value.result.n_solves == 0
    assert main(["design", str(f)]) == 2
    err = capsys.readouterr().err.rstrip().splitlines()
    assert err[0].startswith("qftopt: error: no controller can meet the specs") and len(err[0]) < _FIRST_LINE, err
    assert len(err) >= 2 and all(d.startswith("  ") for d in err[1:]), err     # the details after
    for n in needles:
        assert n in err[0], (case, n, err[0])
    msg = exc.value.result.message
    assert msg.splitlines()[0] in err[0] and len(msg.splitlines()[0]) < _FIRST_LINE


def _messages(tmp_path):
    out = []
    for case, text, _ in CATALOGUE + DESIGN_TIME:
        f = tmp_path / "p.toml"
        f.write_text(text)
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(["design", str(f)])
        out.append((case, rc, err.getvalue().strip()))
    return out


def _catalogue_entry(case: str, rc: int, stderr: str) -> str:
    """One case of docs/errors.md: the first line of the message, then its details as sub-items."""
    first, *details = stderr.splitlines()
    return f"- **{case}** (exit {rc}):\n  ``{first}``" + "".join(f"\n  - ``{d.strip()}``" for d in details)


def test_every_catalogue_message_has_a_short_first_line(tmp_path):
    """Every failure of the catalogue (docs/errors.md) says what failed in a first line under 200
    characters (prefix included); the details, if any, follow on their own indented lines."""
    for case, rc, m in _messages(tmp_path):
        first, *details = m.splitlines()
        assert rc == 2 and first.startswith("qftopt: error: ") and len(first) < _FIRST_LINE, (case, first)
        assert all(d.startswith("  ") and d.strip() for d in details), (case, details)


def test_docs_error_catalogue_is_current(tmp_path):
    """docs/errors.md quotes every case's message verbatim (QFTOPT_WRITE_ERRORS=1 regenerates its table)."""
    page = Path(__file__).resolve().parent.parent / "docs" / "errors.md"
    rows = _messages(tmp_path)
    table = "\n".join(_catalogue_entry(c, rc, m) for c, rc, m in rows)
    text = page.read_text()
    begin, end = "<!-- catalogue: begin -->", "<!-- catalogue: end -->"
    if os.environ.get("QFTOPT_WRITE_ERRORS"):
        head, rest = text.split(begin)
        text = head + begin + "\n" + table + "\n" + end + rest.split(end, 1)[1]
        page.write_text(text)
    assert table in text, "docs/errors.md is stale: rerun with QFTOPT_WRITE_ERRORS=1"
