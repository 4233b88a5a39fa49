"""The sampled loop, for any plant and any controller: the switching schedule of the delayed inputs, the
input history buffer, the controller contract, the one ``simulate`` and its result. This layer knows neither
the linear nor the nonlinear plant family: each family supplies how its plant advances over one sample.

What a user writing a controller of their own reads: the contract (:class:`Controller`), the buffer of
held inputs it is given (:class:`InputHistory`), and the runner of any linear form (:class:`FormFeedback`).
"""

from .form_feedback import FormFeedback
from .history import InputHistory
from .protocol import Controller

__all__ = ["Controller", "InputHistory", "FormFeedback"]
