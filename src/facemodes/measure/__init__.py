"""Stage 2, measure: calibration of the rig, and the neutral and every take measured from stereo images."""
