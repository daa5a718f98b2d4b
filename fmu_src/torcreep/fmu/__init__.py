"""The TorCreep FMU: variable table, direct get/set, build, reference results."""
