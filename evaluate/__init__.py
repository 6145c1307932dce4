"""Closed-loop evaluation of trained models in the simulator (``evaluate-in-sim``)."""
