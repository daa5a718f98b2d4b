"""The simulators that adapt the physics: field (engines), lanes, twin-disc rig, the FMU's stateful rail, extensions."""
