"""Many runs or analyses over a grid of parameters: the sweep, its store and its results."""
