"""Stage 7, live: a face read as it moves, from a stereo stream, its coordinates and expression published per frame."""
