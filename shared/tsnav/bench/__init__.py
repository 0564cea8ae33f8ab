"""`tsnav bench`: what the fabric, the simulator and a local model cost, each against a baseline
measured in the same run."""
