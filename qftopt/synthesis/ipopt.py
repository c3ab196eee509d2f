"""IPOPT backend (CasADi): the DesignProblem's constraints as a smooth NLP with exact derivatives.

``casadi`` is imported here only. One :class:`IpoptModel` is built per active
set and reused for every start point (the NLP is the same, only ``x0``
differs); IPOPT's return statuses are mapped to :class:`~qftopt.synthesis.Status`.

A model built with a ``deadline`` stops IPOPT there (``max_wall_time`` at
construction and an iteration callback for every later solve; such a stop
has status ``max_iter``); with ``on_iteration`` it reports every iteration
(progress heartbeats during long solves).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..bilinear import bilinear_closed_loop_db
from ..problem import (DB, _NUMERATOR, ActiveSet, DesignProblem, closed_loop_db, is_bilinear, point_weights,
                       pool_bilinear, routh_first_column, tracking_backoff, tracking_scale)
from ..specs import Tracking

__all__ = ["IpoptModel", "SolveOutcome", "map_status"]

_STATUS = {
    "Solve_Succeeded": "optimal",
    "Solved_To_Acceptable_Level": "optimal_inaccurate",
    "Feasible_Point_Found": "optimal_inaccurate",
    "Infeasible_Problem_Detected": "infeasible",
    "Maximum_Iterations_Exceeded": "max_iter",
    "Maximum_CpuTime_Exceeded": "max_iter",
    "Maximum_WallTime_Exceeded": "max_iter",
    "Restoration_Failed": "error",
    "Error_In_Step_Computation": "error",
    "Search_Direction_Becomes_Too_Small": "optimal_inaccurate",
    "Diverging_Iterates": "error",
    "Invalid_Number_Detected": "error",
    "User_Requested_Stop": "error",
}


def map_status(ipopt_status: str) -> str:
    """IPOPT return status -> qftopt status name (``optimal``, ``optimal_inaccurate``,
    ``infeasible``, ``max_iter``, ``error``).

    Examples
    --------
    >>> map_status("Solve_Succeeded"), map_status("Infeasible_Problem_Detected")
    ('optimal', 'infeasible')
    """
    return _STATUS.get(ipopt_status, "error")


@dataclass(frozen=True)
class SolveOutcome:
    """One IPOPT run: the controller parameters, IPOPT's and qftopt's status, cost."""

    x: np.ndarray
    objective: float
    status: str
    ipopt_status: str
    iterations: int
    time_s: float
    slack: float = 0.0


class _CasadiOps:
    """numpy-like namespace over casadi for the shared formulas."""

    def __init__(self, ca: Any):
        self.exp, self.log, self.cos, self.sin, self.atan2, self.sqrt, self.tan = (
            ca.exp, ca.log, ca.cos, ca.sin, ca.atan2, ca.sqrt, ca.tan)


def _take(v: Any, idx: Any) -> Any:
    """Entries ``idx`` of the CasADi column vector ``v``, always as a column.

    ``v[list]`` treats a 1x1 symbol as a row vector and returns a *row*
    (``tmax[[0, 0]]`` is 1x2 when one tracking frequency is active): index
    rows and column explicitly.
    """
    rows = [int(i) for i in np.asarray(idx).ravel()]
    if isinstance(v, (np.ndarray, float, int)):     # a constant (the phase of a 0/0 structure): numbers
        import casadi as ca

        a = np.asarray(v, float).ravel()
        return ca.DM(a[rows] if a.size > 1 else np.full(len(rows), float(a[0]) if a.size else 0.0))
    if v.shape[1] != 1:
        raise ValueError(f"expected a column vector, got shape {v.shape}")
    return v[rows, 0]


_CALLBACK_CLASS: Any = None


def _iteration_callback(ca: Any, nx: int, ng: int, deadline: float | None, on_iteration: Any) -> Any:
    """An IPOPT iteration callback (a ``casadi.Callback``) that stops the solve at ``deadline``
    (``time.perf_counter()`` value) and passes ``(iteration, objective)`` to ``on_iteration``."""
    global _CALLBACK_CLASS
    if _CALLBACK_CLASS is None:
        class IterationCallback(ca.Callback):
            def __init__(self, nx: int, ng: int, deadline: float | None, on_iteration: Any) -> None:
                ca.Callback.__init__(self)
                self.sizes = {"f": 1, "x": nx, "lam_x": nx, "g": ng, "lam_g": ng}
                self.deadline, self.on_iteration = deadline, on_iteration
                self.iteration, self.timed_out = 0, False
                self.i_f = list(ca.nlpsol_out()).index("f")
                self.construct("qft_iteration", {})

            def get_n_in(self) -> int:
                return ca.nlpsol_n_out()

            def get_n_out(self) -> int:
                return 1

            def get_name_in(self, i: int) -> str:
                return ca.nlpsol_out(i)

            def get_name_out(self, i: int) -> str:
                return "ret"

            def get_sparsity_in(self, i: int) -> Any:
                return ca.Sparsity.dense(self.sizes.get(ca.nlpsol_out(i), 0), 1)

            def eval(self, arg: Any) -> list:
                self.iteration += 1
                if self.deadline is not None and time.perf_counter() >= self.deadline:
                    self.timed_out = True
                    return [1]  # IPOPT stops: User_Requested_Stop
                if self.on_iteration is not None:
                    try:
                        self.on_iteration(self.iteration, float(arg[self.i_f]))
                    except Exception:  # progress reporting never breaks a solve
                        pass
                return [0]

        _CALLBACK_CLASS = IterationCallback
    return _CALLBACK_CLASS(nx, ng, deadline, on_iteration)


def _poly_jw(ca: Any, coef: np.ndarray, w: Any) -> tuple[Any, Any]:
    """Real and imaginary parts of ``sum c_i (j w)^(n-i)`` for a symbolic ``w``."""
    n = coef.size - 1
    re, im = 0, 0
    for i, c in enumerate(coef):
        p = n - i
        term = c * w ** p
        k = p % 4
        if k == 0:
            re = re + term
        elif k == 1:
            im = im + term
        elif k == 2:
            re = re - term
        else:
            im = im - term
    return re, im


class IpoptModel:
    """The NLP of a :class:`DesignProblem` restricted to an active set.

    Variables ``[x, t_max/t_min per active tracking frequency, objective aux]``;
    constraints as documented in :mod:`qftopt.problem`, each closed-loop and
    tracking constraint tightened by ``backoff_db`` so that the returned
    controller meets the specs with that room. Root magnitudes lie in
    ``[root_range[0] * min(design omega), root_range[1] * max(design omega)]``:
    minimizing ``k_hf`` otherwise pushes zeros of a biproper controller beyond
    any bound (``lim G(s)`` falls while the gain over the band does not).

    ``deadline`` (a ``time.perf_counter()`` value): IPOPT gets the time left
    as ``max_wall_time`` and every solve stops at the deadline (status
    ``max_iter``). ``on_iteration(iteration, objective)`` is called at every
    IPOPT iteration (progress of long solves).
    """

    def __init__(self, problem: DesignProblem, active: ActiveSet, x_ref: np.ndarray, *,
                 backoff_db: float = 1e-3, penalty: float = 100.0, options: dict | None = None,
                 stability_plants: Any = None, root_range: tuple = (1e-2, 10.0), mapped: bool = False,
                 deadline: float | None = None, on_iteration: Any = None):
        import casadi as ca

        t0 = time.perf_counter()
        self.problem = problem
        self.ca = ca
        ops = _CasadiOps(ca)
        st = problem.structure
        pool = problem.pool
        nx = st.n_params
        # mapped=True: an MX graph of mapped scalar functions (built 2-3x faster, evaluated ~1.4x
        # slower: for short runs from pre-solved points); False: one SX expression per row
        Sym = ca.MX if mapped else ca.SX
        self.mapped = bool(mapped)
        x = Sym.sym("x", nx)
        slack = Sym.sym("s")  # elastic variable: every constraint may be violated by s >= 0
        extra: list = []
        g_parts: list = []
        lbg: list = []
        ubg: list = []
        self._aux_init: list = []  # callables x -> initial aux values
        freq_used = np.zeros(pool.n_omega, dtype=bool)
        for m in active.masks:
            freq_used |= m.any(axis=1)
        if problem.objective == "noise":
            freq_used[:] = True
        idx_f = np.flatnonzero(freq_used)
        pos = np.full(pool.n_omega, -1)
        pos[idx_f] = np.arange(idx_f.size)
        # G(j w) at the active frequencies and the closed-loop rows as *mapped* scalar functions:
        # the NLP graph (and its derivatives) is built once per function, not once per row
        xs, ws = ca.SX.sym("x", nx), ca.SX.sym("w")
        lgs, pgs = st.log_response(xs, ws, ops)
        resp = ca.Function("resp", [xs, ws], [lgs, pgs])
        if not mapped:
            lg, pg = st.log_response(x, pool.omega[idx_f], ops)
        elif idx_f.size:
            LG, PG = resp.map(int(idx_f.size))(ca.repmat(x, 1, int(idx_f.size)), ca.DM(pool.omega[idx_f]).T)
            lg, pg = LG.T, PG.T
        else:
            lg = pg = ca.MX(0, 1)
        a = [ca.SX.sym(n) for n in ("lg", "pg", "lp", "pp")]
        cl_funs = {k: ca.Function(f"cl_{k}", a, [closed_loop_db(ops, *a, coef)]) for k, coef in _NUMERATOR.items()}

        def cl_rows(lgi: Any, pgi: Any, lp: np.ndarray, pp: np.ndarray, key: str) -> Any:
            """``closed_loop_db`` of every row (numerator ``key``)."""
            if not mapped:
                return closed_loop_db(ops, lgi, pgi, lp, pp, _NUMERATOR[key])
            n = int(lgi.shape[0])
            return cl_funs[key].map(n)(lgi.T, pgi.T, ca.DM(lp).T, ca.DM(pp).T).T
        ab = [ca.SX.sym(n) for n in ("A", "B", "cpsi", "spsi")]
        ab_funs = {wp: ca.Function(f"cl_ab{int(wp)}", a + ab, [bilinear_closed_loop_db(ops, *a, *ab, wp)])
                   for wp in (False, True)}
        abd = ab + [ca.SX.sym(n) for n in ("D", "cchi", "schi")]      # a general denominator 1 + delta L
        abd_funs = {wp: ca.Function(f"cl_abd{int(wp)}", a + abd, [bilinear_closed_loop_db(ops, *a, *abd[:4], wp,
                                                                                         *abd[4:])])
                    for wp in (False, True)}

        def ab_rows(lgi: Any, pgi: Any, lp: np.ndarray, pp: np.ndarray, br: Any) -> Any:
            """``bilinear_closed_loop_db`` of every row (coefficients ``br``, one per row)."""
            vals = (lp, pp, br.A, br.B, br.cpsi, br.spsi)
            den = () if br.delta is None else (br.D, br.cchi, br.schi)
            if not mapped:     # the constants as DM columns (no numpy array meets a symbol)
                cols = [ca.DM(np.asarray(v, float).reshape(-1, 1)) for v in vals + den]
                return bilinear_closed_loop_db(ops, lgi, pgi, *cols[:6], br.worst_phase, *cols[6:])
            n = int(lgi.shape[0])
            consts = [ca.DM(np.asarray(v, float)).T for v in vals + den]
            funs = ab_funs if br.delta is None else abd_funs
            return funs[br.worst_phase].map(n)(lgi.T, pgi.T, *consts).T
        for i_spec, (spec, m, wl, dl) in enumerate(zip(problem.specs, active.masks, pool.weight_log, pool.delta_db)):
            fi, pi = np.nonzero(m)
            if fi.size == 0:
                continue
            lgi = _take(lg, pos[fi])
            pgi = _take(pg, pos[fi])
            if is_bilinear(spec):
                br = pool_bilinear(pool, i_spec).points(fi, pi)
                c = ab_rows(lgi, pgi, pool.log_mag[fi, pi], pool.phase[fi, pi], br) \
                    - ca.DM(DB * point_weights(wl, fi, pi)) - slack
                g_parts.append(c)
                lbg += [-np.inf] * fi.size
                ubg += [-backoff_db] * fi.size
            elif isinstance(spec, Tracking):
                t = cl_rows(lgi, pgi, pool.log_mag[fi, pi], pool.phase[fi, pi], "L")
                freqs, inv = np.unique(fi, return_inverse=True)
                tmax = Sym.sym(f"tmax{len(extra)}", freqs.size)
                tmin = Sym.sym(f"tmin{len(extra)}", freqs.size)
                extra += [tmax, tmin]
                sc = tracking_scale(dl[freqs])   # rows scaled by 1/delta (see tracking_scale)
                sc_r = sc[inv]
                g_parts += [(t - _take(tmax, inv)) * sc_r, (_take(tmin, inv) - t) * sc_r,
                            (tmax - tmin - slack) * sc]
                n_r = fi.size
                lbg += [-np.inf] * (2 * n_r) + [-np.inf] * freqs.size
                ubg += [0.0] * (2 * n_r) + list((dl[freqs] - tracking_backoff(backoff_db, dl[freqs])) * sc)
                self._aux_init.append(("track", fi, pi, freqs, inv))
            else:
                c = cl_rows(lgi, pgi, pool.log_mag[fi, pi], pool.phase[fi, pi], spec.numerator) \
                    - ca.DM(DB * point_weights(wl, fi, pi)) - slack
                g_parts.append(c)
                lbg += [-np.inf] * fi.size
                ubg += [-backoff_db] * fi.size
        # stability: Routh first column of every plant's shifted, scaled characteristic polynomial
        if problem.stability and problem.groups:
            numg, deng = st.polynomial_coefficients(xs, ops)   # SX, wrapped into a Function of x below
            numr, denr = st.polynomial_coefficients(np.asarray(x_ref, float), np)
            for group, M, _scale in problem.stability_system(x_ref, stability_plants):
                coef = problem.char_coefficients(group, numg, deng, wrap=ca.DM)
                n = len(coef) - 1
                shifted = [sum(coef[i] * M[i, j] for i in range(n + 1) if M[i, j] != 0) for j in range(n + 1)]
                # the same entries at x_ref, for scaling (a positive factor keeps every sign)
                cr = problem.char_coefficients(group, numr, denr)
                cr = [np.broadcast_to(np.asarray(c, float), (len(group.plants),)) for c in cr]
                sr = np.array(cr).T @ M
                with np.errstate(all="ignore"):
                    ref = routh_first_column([sr[:, j] for j in range(n + 1)])
                for r, rv in zip(routh_first_column(shifted), ref):
                    r = ca.SX(r) if not isinstance(r, ca.SX) else r
                    if r.is_constant():
                        continue  # e.g. the leading coefficient 1 of a strictly proper loop
                    if mapped:
                        r = ca.Function("routh", [xs], [r])(x)
                    else:
                        r = ca.substitute(r, xs, x)
                    rv = np.abs(np.asarray(rv, float))
                    rv = np.where(np.isfinite(rv), rv, 1.0)
                    norm = np.maximum(rv, 1e-6 * max(float(rv.max()), 1e-300))
                    g_parts.append(r * ca.DM(1.0 / norm))  # hard: never relaxed
                    lbg += [0.0] * r.numel()
                    ubg += [np.inf] * r.numel()
        # objective
        k0 = problem.templates.nominal_index
        obj_aux = None
        self.penalty = float(penalty)
        if problem.objective == "hf_gain":
            f = x[0]
        elif problem.objective == "noise":
            obj_aux = Sym.sym("peak")
            c = cl_rows(lg, pg, pool.log_mag[idx_f, k0], pool.phase[idx_f, k0], "G")
            g_parts.append(c - obj_aux)
            lbg += [-np.inf] * idx_f.size
            ubg += [0.0] * idx_f.size
            f = obj_aux / 20.0
        else:  # crossover: |L0(j w_c)| = 1, minimize ln w_c
            obj_aux = Sym.sym("lnwc")
            wc = ca.exp(obj_aux)
            # the nominal plant's rational in the controller's plane: s, or w' at nu = (2/T) tan(wc T/2)
            from .discrete import plane_models

            models = plane_models(problem.templates)
            num = np.trim_zeros(np.asarray(models.num[k0], float), "f")
            den = np.trim_zeros(np.asarray(models.den[k0], float), "f")
            wp = wc if st.dt is None else (2.0 / st.dt) * ca.tan(wc * (st.dt / 2.0))
            nr, ni = _poly_jw(ca, num, wp)
            dr, di = _poly_jw(ca, den, wp)
            lgc, _ = st.log_response(x, wc, ops)
            l0 = lgc + 0.5 * ca.log(nr ** 2 + ni ** 2) - 0.5 * ca.log(dr ** 2 + di ** 2)
            g_parts.append(l0)
            lbg.append(0.0)
            ubg.append(0.0)
            f = obj_aux
        if obj_aux is not None:
            extra.append(obj_aux)
        extra.append(slack)
        f = f + self.penalty * slack
        w = ca.vertcat(x, *extra)
        g = ca.vertcat(*g_parts) if g_parts else Sym.zeros(0)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-6, "ipopt.constr_viol_tol": 1e-7,
                "ipopt.max_iter": 200, "ipopt.mu_strategy": "adaptive",
                "ipopt.bound_relax_factor": 0.0}
        for k, v in (options or {}).items():
            opts[k if k.startswith("ipopt.") or k in ("print_time",) else f"ipopt.{k}"] = v
        self._callback = None
        if deadline is not None:
            left = max(deadline - time.perf_counter(), 1e-3)
            opts["ipopt.max_wall_time"] = min(float(opts.get("ipopt.max_wall_time", left)), left)
        if deadline is not None or on_iteration is not None:
            self._callback = _iteration_callback(ca, int(w.numel()), int(g.numel()), deadline, on_iteration)
            opts["iteration_callback"] = self._callback
        self.solver = ca.nlpsol("qft", "ipopt", {"x": w, "f": f, "g": g}, opts)
        self._g = ca.Function("g", [w], [g])
        self.lbg = np.array(lbg, dtype=float)
        self.ubg = np.array(ubg, dtype=float)
        self.nx = nx
        self.n_extra = int(w.numel()) - nx
        band = problem.omega_band
        lo, hi = st.bounds(band[0] * root_range[0], band[1] * root_range[1])
        self.lbx = np.r_[lo, np.full(self.n_extra - 1, -1e3), 0.0]
        self.ubx = np.r_[hi, np.full(self.n_extra, 1e3)]
        if problem.objective == "crossover" and st.dt is not None:   # ln w_c below the Nyquist frequency
            from .discrete import pool_top

            self.ubx[nx + self.n_extra - 2] = math.log(pool_top(st.dt))
        self.n_constraints = int(g.numel())
        self.build_s = time.perf_counter() - t0

    def _initial_aux(self, x: np.ndarray) -> np.ndarray:
        prob = self.problem
        vals = []
        t_all = None
        for item in self._aux_init:
            _, fi, pi, freqs, inv = item
            if t_all is None:
                t_all = prob.tracking_values(x)
            t = t_all[fi, pi]
            tmax = np.full(freqs.size, -np.inf)
            tmin = np.full(freqs.size, np.inf)
            np.maximum.at(tmax, inv, t)
            np.minimum.at(tmin, inv, t)
            vals += [tmax, tmin]
        if prob.objective == "noise":
            vals.append([prob.objective_value(x)])
        elif prob.objective == "crossover":
            vals.append([prob.objective_value(x)])
        out = np.concatenate([np.atleast_1d(np.asarray(v, float)) for v in vals]) if vals else np.zeros(0)
        return np.where(np.isfinite(out), out, 0.0)

    def _initial_slack(self, w0: np.ndarray) -> float:
        g0 = np.asarray(self._g(w0), float).ravel()
        with np.errstate(invalid="ignore"):
            viol = np.maximum(g0 - self.ubg, self.lbg - g0)
        viol = viol[np.isfinite(viol)]
        return float(max(0.0, viol.max() if viol.size else 0.0)) + 1.0

    def solve(self, x0: np.ndarray, *, elastic: bool = True) -> SolveOutcome:
        """Run IPOPT from ``x0`` (controller parameters; auxiliaries initialized from it).

        ``elastic``: first minimize ``objective + penalty * s`` with every
        constraint relaxed by ``s >= 0`` (a strictly feasible start, whatever
        ``x0``), then, if ``s`` reached zero, solve the hard problem from there.
        The returned ``objective`` excludes the penalty; ``slack`` is the final
        elastic violation (0 for the hard phase).
        """
        t0 = time.perf_counter()
        cb = self._callback
        if cb is not None:
            cb.iteration, cb.timed_out = 0, False
        x0 = np.clip(np.asarray(x0, float), self.lbx[:self.nx], self.ubx[:self.nx])
        w0 = np.r_[x0, self._initial_aux(x0), 0.0]
        w0[-1] = self._initial_slack(w0) if elastic else 0.0
        iters = 0
        phases = (("elastic", np.inf), ("hard", 0.0)) if elastic else (("hard", 0.0),)
        ipst, xs, obj, slack = "not run", x0, math.inf, math.inf
        for name, s_max in phases:
            ubx = self.ubx.copy()
            ubx[-1] = s_max
            lbx = self.lbx
            if name == "hard":
                w0 = w0.copy()
                w0[-1] = 0.0
            try:
                sol = self.solver(x0=w0, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
                stats = self.solver.stats()
                ipst = str(stats.get("return_status", "unknown"))
                w = np.asarray(sol["x"], float).ravel()
                iters += int(stats.get("iter_count", 0))
            except RuntimeError as exc:  # evaluation errors inside IPOPT
                ipst = f"exception: {exc}"
                break
            if not np.all(np.isfinite(w)):
                ipst = "Invalid_Number_Detected"
                break
            xs, slack = w[:self.nx], float(w[-1])
            obj = float(sol["f"]) - self.penalty * slack
            w0 = w
            if (cb is not None and cb.timed_out) or ipst == "Maximum_WallTime_Exceeded":
                break  # the deadline: no further phase
            if name == "elastic" and slack > 1e-3:
                ipst = "Infeasible_Problem_Detected" if map_status(ipst).startswith("optimal") else ipst
                break  # the least violation is positive: infeasible from this start
        status = map_status(ipst) if not ipst.startswith("exception") else "error"
        if cb is not None and cb.timed_out:
            ipst, status = "Time_Limit_Reached (User_Requested_Stop)", "max_iter"
        return SolveOutcome(xs, obj, status, ipst, iters, time.perf_counter() - t0, slack)
