"""Reference-problem catalogue for the synthesis backends.

Each entry builds ``(templates, specs, structure)``; tests run every entry
against every installed backend and check each result with an independent
verification (python-control frequency responses and closed-loop poles).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import control

import qftopt as qft


@dataclass(frozen=True)
class ReferenceProblem:
    name: str
    build: Callable[[], tuple]
    slow: bool = False
    note: str = ""


def _servo_lead_lag():
    p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    ts = qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4)
    specs = [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])]
    return ts, specs, qft.ControllerStructure(1, 1)


def _first_order_pi():
    p = qft.UncertainPlant.from_expression("k/(tau*s+1)", {"k": (1, 3), "tau": (0.5, 2)},
                                           nominal={"k": 1, "tau": 1})
    ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=3)
    specs = [qft.RobustStability(1.25), qft.Sensitivity(0.2, omega=[0.1])]
    return ts, specs, qft.ControllerStructure(1, 1)


def _example2(zeros: int, poles: int):
    def build():
        pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
        return pr.templates, list(pr.specs), qft.ControllerStructure(zeros, poles)
    return build


def _fjr_2_2():
    from qftopt.fjr import paper_problem

    ts, specs = paper_problem()
    return ts, list(specs), qft.ControllerStructure(2, 2)


CATALOGUE = [
    ReferenceProblem("servo_lead_lag", _servo_lead_lag),
    ReferenceProblem("first_order_lag", _first_order_pi),
    ReferenceProblem("example2_1_2", _example2(1, 2), slow=True,
                     note="QFT Toolbox Example 2, 1 zero / 2 poles"),
    ReferenceProblem("fjr_2_2", _fjr_2_2, slow=True,
                     note="the FJR paper problem (297 LTIE plants), the paper's 2 zero / 2 pole structure"),
]


#: The QFT Toolbox's published Example 2 design (``qftex2``; 2 zeros / 3 poles, k_hf = 3.0787e6).
PUBLISHED_EX2_G = control.tf([3.0787e6, 3.5365e8, 3.8529e8], [1.0, 1.5288e3, 1.0636e6, 4.2810e7])


def tolerance_tf() -> tuple[control.TransferFunction, control.TransferFunction]:
    """Example 2's tracking tolerances (for hand-built variants)."""
    return (control.tf([120], [1, 17, 82, 120]), control.tf([0.6584, 19.752], [1, 4, 19.752]))
