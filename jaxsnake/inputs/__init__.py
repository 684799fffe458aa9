"""Inputs and gaits: torques or prescribed shape motions, as PyTrees of parameters."""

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
