"""The run's own error."""


class RunError(RuntimeError):
    """A run stopped: the message is the diagnosis; outputs so far are kept.

    A message that starts with ``"checkpoint"`` says the checkpoint could not be used
    (the sweep then starts the run afresh).
    """
