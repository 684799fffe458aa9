"""Controls and gaits, as PyTrees of parameters: how controls enter a simulation
(`_inputs.py`: `Torque`, `FeedbackTorque`, `PrescribedShape`) and the time signals they
carry (`_signals.py`: `SinusoidalGait`, `FourierGait`, `ConstantSignal`; a new signal is a
new class there). They act on a system's `actuated` coordinates but know no particular
system: the snakeboard's gait presets live beside it, in `jaxsnake.systems`."""

from ._inputs import AbstractInput as AbstractInput
from ._inputs import AbstractTorque as AbstractTorque
from ._inputs import FeedbackTorque as FeedbackTorque
from ._inputs import PrescribedShape as PrescribedShape
from ._inputs import Torque as Torque
from ._signals import AbstractSignal as AbstractSignal
from ._signals import ConstantSignal as ConstantSignal
from ._signals import FourierGait as FourierGait
from ._signals import SinusoidalGait as SinusoidalGait
from ._signals import signal_derivatives as signal_derivatives
