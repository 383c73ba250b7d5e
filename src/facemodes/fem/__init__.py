"""Stage 4, fem: the shell model of the neutral and its modal basis (the project's solver or CalculiX)."""
