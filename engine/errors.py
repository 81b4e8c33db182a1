"""The engine's two error families (after ASE's calculator errors).

- `SetupError`: the input cannot be simulated (NaN, negative stiffness, particles outside the
  periodic cell, a cell smaller than twice a bond, a time step above the stability limit). Raised
  before any step runs.
- `SimulationError`: a run went wrong (non-finite force, kinetic-energy runaway). Carries the step
  and the offending bond so that the failure can be located; a run never returns silent NaNs.
"""

from __future__ import annotations


class SetupError(ValueError):
    """Input that cannot be simulated; raised before the first step."""


class SimulationError(RuntimeError):
    """A failure during a run.

    Attributes
    ----------
    step : int
        Global step index (since the simulation was created) at which the failure was detected.
    bond : int
        Index of the offending bond (-1 when the failure is not attached to one bond).
    """

    def __init__(self, message: str, step: int = -1, bond: int = -1) -> None:
        super().__init__(f"{message} (step {step}, bond {bond})")
        self.step = int(step)
        self.bond = int(bond)
