"""The bus kernel: the wire protocol, Zenoh sessions and the service base, one configuration
system, the router, user errors, and the grammars of the two texts on the wire."""
