"""The simulated workcell and the three primitives (grasp, push, poke), defined once."""
