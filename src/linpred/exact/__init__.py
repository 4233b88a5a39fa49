"""The exact sampled loop: the lifted loop of any linear form, the period map of a loop with delay schedules,
its certified spectrum, sensitivities and edges."""
