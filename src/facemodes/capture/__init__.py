"""Stage 1, capture: the embedded phantom (procedural and ICT faces, expressions, camera effects) rendered as a
stereo dataset with its ground truth."""
