# TEMP SHIM until merge: the core helper's jaxmvd/spec.py replaces this file.
from jaxmvd.trainer import WeightMemoryError  # noqa: F401
