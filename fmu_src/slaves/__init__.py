"""pythonfmu slaves: thin FMI adapters around the physics and control classes of fmu_src."""
