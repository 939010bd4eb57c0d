"""The Python slaves of the embedded-Python runtime (fmu_src/c/backend_python.c): thin adapters around the models."""
