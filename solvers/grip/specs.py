"""Registry declaration of GRIP (light: imports only mssbcr.registry; torch is imported when solving)."""

from mssbcr.registry import MethodSpec

GRIP = MethodSpec(
    name="grip",
    target="solvers.compose.grip:grip",
    warmup="solvers.compose.grip:warm_up",
    tier="solvers.compose.grip:tier",
    description="the best answer in milliseconds at N 10-1,000 (learned); search=True to spend a time limit",
    requires=("torch",),
    extra="grip",
    scalable=True,
)
