"""The physics, as small pure functions: Hertz contact and Kalker, Polach, the TOR product model (Eq. 2-9), lanes, damage."""
