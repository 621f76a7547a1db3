"""The ``dynalab`` command line.

Every user mistake ends in one clear line on stderr and a non-zero exit code,
never a traceback.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

__all__ = ["main"]


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def _van_der_pol(t, y, mu=1.0):
    return [y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]]


def cmd_demo(args) -> int:
    """Solve the Van der Pol oscillator with ode45 and ode23 and print what happened."""
    from . import ode23, ode45, odeset

    print("Van der Pol oscillator, mu = 1, y(0) = [2, 0], t in [0, 20]")
    for solver in (ode45, ode23):
        for rtol in (1e-3, 1e-6):
            sol = solver(_van_der_pol, [0, 20], [2.0, 0.0], odeset(RelTol=rtol, AbsTol=rtol * 1e-3))
            y_end = sol.y[-1]
            print(f"  {sol.solver:6s} RelTol={rtol:<6g} steps={sol.stats.nsteps:<5d} "
                  f"failed={sol.stats.nfailed:<4d} f-evals={sol.stats.nfevals:<6d} "
                  f"y(20) = [{y_end[0]: .8f}, {y_end[1]: .8f}]")
    sol = ode45(_van_der_pol, [0, 20], [2.0, 0.0], odeset(RelTol=1e-6))
    print(f"  dense output: y(10) = {np.array2string(sol(10.0), precision=8)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dynalab", description="dynalab: simulate nonlinear dynamical systems.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    demo = sub.add_parser("demo", help="solve a small problem with ode45 and ode23")
    demo.set_defaults(func=cmd_demo)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return args.func(args)
    except CliError as exc:
        print(f"dynalab: error: {exc}", file=sys.stderr)
        return 2
