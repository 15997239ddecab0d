"""Model updating: the twin's parameters fitted to measured modes (``vib-twin calibrate``)."""
