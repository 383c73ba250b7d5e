"""Stage 3, surface: the measured neutral repaired into the FE surface, and the takes' displacements carried
onto it."""
