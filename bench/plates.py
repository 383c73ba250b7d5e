"""Convergence of the shell element on square plates against the published thin-plate values.

    python bench/plates.py [--divisions 10 20 40]

Clamped: Leissa, lambda^2 = omega a^2 sqrt(rho h / D) = 35.99, 73.41, 73.41, 108.27, 131.64, 132.24.
Simply supported (pinned): Navier, (m^2 + n^2) pi^2 = 19.74, 49.35, 49.35, 78.96.
Prints the relative error (%) per mode for lumped and consistent mass.
"""

import argparse

import numpy as np

from facemodes.fem.modal_basis import modal_basis
from facemodes.fem.shell_model import Material
from facemodes.io.mesh import structured_plate

LEISSA_CLAMPED = np.array([35.99, 73.41, 73.41, 108.27, 131.64, 132.24])
NAVIER_SS = np.pi**2 * np.array([2, 5, 5, 8])


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--divisions", type=int, nargs="+", default=[10, 20, 40])
    args = p.parse_args()
    plate, a, h = Material(), 100.0, 1.0  # the default material: lambda^2 is dimensionless
    D = plate.E_mpa * h**3 / (12 * (1 - plate.nu**2))
    to_lambda2 = 2 * np.pi * a**2 * np.sqrt(plate.rho_t_per_mm3 * h / D)
    for n in args.divisions:
        v, f = structured_plate(a, a, n, n)
        for mass in ("lumped", "consistent"):
            for boundary, ref in (("clamped", LEISSA_CLAMPED), ("pinned", NAVIER_SS)):
                basis = modal_basis(v, f, h, n_modes=len(ref), boundary=boundary, mass=mass)
                err = 100 * (basis.frequency_hz * to_lambda2 / ref - 1)
                print(f"{n:3d}x{n:<3d} {mass:10s} {boundary:8s} " + " ".join(f"{e:+6.2f}%" for e in err))


if __name__ == "__main__":
    main()
