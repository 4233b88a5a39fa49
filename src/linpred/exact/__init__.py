"""The exact sampled loop: the lifted loop of any linear form, its certified spectrum, sensitivities and edges."""
