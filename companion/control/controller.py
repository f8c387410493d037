"""One interface over the controllers: ``Controller.step(state, ref, memory, dt)``.

A :class:`Controller` is frozen: it holds the parameters and the controller's *own* vehicle
model (never the plant's), and every call returns a new memory. The same object runs in the
in-process simulation, against the SITL bridge and in flight.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from companion.control.annb import AnnbMemory, AnnbParams, annb_initial_memory, annb_step
from companion.control.pid import PidMemory, PidParams, pid_initial_memory, pid_step
from companion.control.types import ControlOutput, Reference, VehicleState
from companion.model.arm import VehicleModel

Memory = AnnbMemory | PidMemory


@dataclass(frozen=True, eq=False)
class Controller:
    name: str
    params: AnnbParams | PidParams
    model: VehicleModel

    @property
    def kind(self) -> str:
        return "annb" if isinstance(self.params, AnnbParams) else "pid"

    @property
    def coupling_model(self) -> str:
        return self.params.coupling_model

    def initial_memory(self) -> Memory:
        if isinstance(self.params, AnnbParams):
            return annb_initial_memory(self.params)
        return pid_initial_memory(self.params)

    def held(self, before: Memory, after: Memory, climbing: bool = False) -> Memory:
        """``after`` with what accumulates over time taken back from ``before``: the PID's
        integrators, ANNB's network weights. For cycles where the vehicle is not yet flying
        (motors spooling, still on the ground): a ground reaction is no disturbance to learn,
        and an integrator wound up against it flips the vehicle as it leaves the ground.

        ``climbing``: the reference is above a vehicle still on the ground. The vertical
        channel then keeps what it learned: the weight the ground still carries is thrust the
        model lacks (a heavier or weaker vehicle than its file), and the firmwares' own
        take-offs let their vertical integrators run for it. Without it such a vehicle sits
        light on its skids until the position error alone makes up the thrust."""
        if isinstance(after, AnnbMemory):
            W = before.W.copy()
            if climbing:
                W[2] = after.W[2]  # channel z
            return replace(after, W=W)
        i_vel = before.i_vel.copy()
        if climbing:
            i_vel[2] = after.i_vel[2]
        return replace(after, i_vel=i_vel, i_rate=before.i_rate)

    def step(self, state: VehicleState, ref: Reference, memory: Memory,
             dt_s: float) -> tuple[ControlOutput, Memory]:
        if isinstance(self.params, AnnbParams):
            return annb_step(state, ref, self.params, self.model, memory, dt_s)
        return pid_step(state, ref, self.params, self.model, memory, dt_s)
