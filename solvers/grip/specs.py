"""Registry declaration of GRIP (light: imports only mssbcr.registry; torch is imported when solving)."""

from mssbcr.registry import MethodSpec

GRIP = MethodSpec(
    name="grip",
    target="solvers.grip.inference:run",
    warmup="solvers.grip.inference:warm_up",
    description="GRIP (learned): attention encoder, node-to-agent policy, pruning and reinsertion",
    requires=("torch",),
    extra="grip",
)
