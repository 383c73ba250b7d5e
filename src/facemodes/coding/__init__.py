"""Stage 5, coding: displacements projected on the modal basis, statistics, semantic modes, recognition,
synthesis, and the model fit."""
