"""Drive circuits (MODEL.md section 7): element lists stamped by modified nodal analysis, controllers as
state machines on IDA roots, netlists, topology presets and a standalone transient (docs/circuits.md)."""

from .controllers import (Condition, Guard, State, StateMachine, bcm_follower, clock, comparator,
                          hysteresis_follower, schedule, threshold)
from .elements import (ActuatorPort, Capacitor, Circuit, Coupling, CurrentSource, Diode, DiodeModel, Inductor,
                       Resistor, Switch, SwitchModel, VoltageSource, transformer)
from .mna import Assembly, FixedCapacitor

__all__ = ["ActuatorPort", "Assembly", "Capacitor", "Circuit", "Condition", "Coupling", "CurrentSource", "Diode",
           "DiodeModel", "FixedCapacitor", "Guard", "Inductor", "Resistor", "State", "StateMachine", "Switch",
           "SwitchModel", "VoltageSource", "bcm_follower", "clock", "comparator", "hysteresis_follower",
           "schedule", "threshold", "transformer"]
