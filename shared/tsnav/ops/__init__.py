"""The operator's tools: bringing a system up and down, a local system for a run, the taps, a
locked-down deployment, and the services' cores in one process."""
