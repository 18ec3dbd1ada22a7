"""The system roadrec integrates, for integrators outside it (``roadrec problem``).

A :class:`Problem` is ``simulate``'s plant over a road (``model=``) or ``cosim``'s test plant,
recovery plant and controller (``test_model=``, ``recovery_model=``), as ``M y' = f(t, y)``
with ``M`` diagonal: the same right-hand side (road and noise held linearly between samples),
mass matrix, consistent initial state and output map roadrec's integrator uses, and roadrec's
own solution as a reference. scipy's solvers take it as it is::

    >>> import roadrec, scipy.integrate
    >>> road = roadrec.road.generate(road_class="C", length_m=2, seed=1)
    >>> p = roadrec.problem(road, model="macpherson")
    >>> sol = scipy.integrate.solve_ivp(p.fun, (0, p.t_end), p.y0, method="Radau", jac=p.jac,
    ...                                 t_eval=p.t_eval, rtol=1e-6, atol=p.atol(1e-6))
    >>> acc = p.outputs(sol.t, sol.y)["body_acc_mps2"]
    >>> ref = p.solve(rtol=1e-10)["body_acc_mps2"]

Work is counted: ``p.counts`` holds the evaluations of ``f`` made through ``fun`` and inside
``jac`` (the Jacobian is by central differences, ``2 n`` evaluations), deterministic where
wall time is not.
"""

from __future__ import annotations

import json
from typing import Any, Dict, Optional

import numpy as np

from . import _arguments, _roadrec

__all__ = ["Problem", "problem"]


def _array(values: bytes) -> np.ndarray:
    return np.frombuffer(values, dtype="<f8")


class Problem:
    """``roadrec problem`` as an object: ``Problem(road, model="macpherson")`` for the plant
    alone, ``Problem(road, test_model="macpherson", recovery_model="macpherson",
    h_per_s=[...])`` for the pair. Options are ``roadrec problem``'s, with underscores;
    ``road`` is a dict of numpy arrays by column name or a path. Bad input raises
    ``ValueError`` with the command line's message.

    Attributes: ``n`` (states), ``state_names``, ``mass`` (the diagonal of ``M``: 1, or 0 for
    an algebraic state), ``y0``, ``channels`` (names of :meth:`outputs`), ``t_eval`` (the
    sample times), ``t_end``, ``description`` (``roadrec problem --json``)."""

    def __init__(self, road: Any, **options: Any) -> None:
        import tempfile

        if "road_class" in options:
            raise ValueError("road_class is for roadrec.road.generate: give a road")
        with tempfile.TemporaryDirectory(prefix="roadrec-problem-") as tmp:
            args, _, _ = _arguments([], {"road": road, **options}, {"road": "--road"}, {}, tmp)
            self._native = _roadrec.Problem(args)
        self.description: Dict[str, Any] = json.loads(self._native.describe())
        d = self.description
        self.kind: str = d["kind"]
        self.n: int = d["states"]
        self.state_names = list(d["state_names"])
        self.mass = np.asarray(d["mass_diagonal"], dtype=float)
        self.y0 = np.asarray(d["initial_state"], dtype=float)
        self.channels = list(d["channels"])
        self.rate_hz: float = d["rate_hz"]
        self.samples: int = d["samples"]
        self.t_eval = np.arange(self.samples) / self.rate_hz
        self.t_end: float = float(self.t_eval[-1])

    def __repr__(self) -> str:
        return f"<roadrec.Problem {self.kind}: {self.n} states, {self.samples} samples at {self.rate_hz} Hz>"

    @staticmethod
    def _bytes(y: Any) -> bytes:
        return np.ascontiguousarray(y, dtype="<f8").tobytes()

    def fun(self, t: float, y: np.ndarray) -> np.ndarray:
        """``f(t, y)`` (scipy's ``fun``)."""
        return _array(self._native.rhs(float(t), self._bytes(y))).copy()

    def jac(self, t: float, y: np.ndarray) -> np.ndarray:
        """``df/dy`` at ``(t, y)``, ``n x n`` (scipy's ``jac``), by central differences."""
        return _array(self._native.jacobian(float(t), self._bytes(y))).reshape((self.n, self.n), order="F").copy()

    def atol(self, atol: float, velocity_atol_scale_per_s: float = 1.0) -> np.ndarray:
        """The absolute tolerance per state roadrec uses: ``atol`` for positions, rotations and
        road inputs, ``atol * velocity_atol_scale_per_s`` for velocities."""
        return _array(self._native.absolute_tolerances(float(atol), float(velocity_atol_scale_per_s))).copy()

    def outputs(self, t: Any, y: Any) -> Dict[str, np.ndarray]:
        """The records at times ``t`` (k values) of the states ``y`` (``n x k``, as scipy's
        ``sol.y``): a dict of arrays by channel name, ``time_s`` first."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        y = np.asarray(y, dtype=float).reshape((self.n, len(t)))
        columns = _array(self._native.outputs(list(map(float, t)), self._bytes(y.T))).reshape((len(self.channels), len(t)))
        result = {"time_s": t.copy()}
        result.update({name: columns[k].copy() for k, name in enumerate(self.channels)})
        return result

    @property
    def counts(self) -> Dict[str, int]:
        """Evaluations since the last :meth:`reset_counts`: ``rhs`` (through :meth:`fun`),
        ``jacobians`` and ``rhs_in_jacobians``."""
        rhs, jacobians, inside = self._native.counts()
        return {"rhs": rhs, "jacobians": jacobians, "rhs_in_jacobians": inside}

    def reset_counts(self) -> None:
        """Forgets the counts."""
        self._native.reset_counts()

    def solve_ivp(self, method: str = "Radau", rtol: float = 1e-6, atol: Optional[float] = None, stop_at_samples: bool = True, **options: Any) -> Dict[str, Any]:
        """Solves the problem with ``scipy.integrate.solve_ivp`` (``method`` any of its own or
        a solver class) on the sample grid, with :meth:`jac` and roadrec's absolute tolerances
        (``atol`` for positions and velocities alike; default ``rtol``). With
        ``stop_at_samples`` (the default, as roadrec's integrator does) each sample interval is
        its own integration, so no step straddles the kink the linearly held road makes at
        every sample; without it scipy steps freely and interpolates (the pair's recovered road
        is then about 1e4 times less accurate at rtol 1e-8: the kinks, not the method). Returns
        :meth:`outputs` at the samples plus ``counts``, ``wall_time_s`` and scipy's ``nfev``
        and ``njev``."""
        import time

        import scipy.integrate

        tolerances = self.atol(rtol if atol is None else atol)
        self.reset_counts()
        clock = time.perf_counter()
        nfev = njev = 0
        if stop_at_samples:
            y = self.y0.copy()
            states = [y]
            for k in range(1, self.samples):
                sol = scipy.integrate.solve_ivp(self.fun, (self.t_eval[k - 1], self.t_eval[k]), y, method=method, jac=self.jac, rtol=rtol, atol=tolerances, **options)
                if sol.status != 0:
                    raise RuntimeError(f"scipy {method} failed in sample interval {k}: {sol.message}")
                nfev, njev = nfev + sol.nfev, njev + sol.njev
                y = sol.y[:, -1]
                states.append(y)
            t, ys = self.t_eval, np.array(states).T
        else:
            sol = scipy.integrate.solve_ivp(self.fun, (0.0, self.t_end), self.y0, method=method, jac=self.jac, t_eval=self.t_eval, rtol=rtol, atol=tolerances, **options)
            if sol.status != 0:
                raise RuntimeError(f"scipy {method} failed: {sol.message}")
            t, ys, nfev, njev = sol.t, sol.y, sol.nfev, sol.njev
        wall = time.perf_counter() - clock
        result: Dict[str, Any] = self.outputs(t, ys)
        result.update({"counts": self.counts, "wall_time_s": wall, "nfev": nfev, "njev": njev})
        return result

    def solve(
        self,
        method: str = "bdf",
        rtol: float = 1e-10,
        atol: Optional[float] = None,
        velocity_atol_scale_per_s: float = 1.0,
        free_steps: bool = False,
        max_steps: int = 10_000_000,
    ) -> Dict[str, Any]:
        """roadrec's own solution (``bdf``, ``esdirk34``, ``tr-bdf2`` or the fixed-step ``radau``) on the sample grid, the
        GIL released: a dict of arrays by channel name (``time_s`` first) plus ``statistics``
        and ``wall_time_s``. The default is the reference of ``roadrec problem --out``: BDF at
        rtol = atol = 1e-10, velocities at atol."""
        names, columns, statistics, wall = self._native.solve(
            method, float(rtol), float(rtol if atol is None else atol), float(velocity_atol_scale_per_s), bool(free_steps), int(max_steps)
        )
        result: Dict[str, Any] = {name: _array(column).copy() for name, column in zip(names, columns)}
        result["statistics"] = json.loads(statistics)
        result["wall_time_s"] = wall
        return result


def problem(road: Any, **options: Any) -> Problem:
    """``roadrec problem`` as a function: the :class:`Problem` for ``road`` and ``options``."""
    return Problem(road, **options)

