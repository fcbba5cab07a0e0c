"""Unicycle motion of a disc in a pymunk space whose static shapes are the obstacle edges.

Each step commands the body's velocity from (v, ω) and lets pymunk resolve contacts: the disc stops at
a wall and slides along it (friction 0), never passing through. A wall thinner than the disc cannot be
tunnelled as long as the move per substep is below the radius (0.025 m vs 0.2 m for the robot, 0.06 m
vs 0.25 m for the human avatar); the constructor refuses bodies that break that bound.

The command is applied in the body's `velocity_func`, which Chipmunk calls *after* collision detection
and before the contact solver: velocity set from outside before `space.step` is integrated into the
position before any contact is found, and the disc then sinks ~0.1 m into walls
(https://github.com/viblo/pymunk/issues/186).
The price is Chipmunk's order of work: positions are integrated at the start of a step with the
velocity solved in the previous one, so motion lags the command by one substep (dt / substeps).
Resting penetration is the collision slop, 2 mm.

Heading is integrated exactly (θ += ω·dt); the velocity direction of each substep uses the heading at
the substep's midpoint.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from sim.geometry import wrap_angle
from sim.world import AgentBody, Workspace


class Dynamics:
    """The agent's body in a pymunk space. Not thread-safe; one per episode."""

    def __init__(
        self,
        workspace: Workspace,
        body: AgentBody,
        start_pose: tuple[float, float, float],
        dt_s: float,
        *,
        substeps: int = 2,
    ) -> None:
        if body.max_speed_mps * dt_s / substeps >= 0.5 * body.radius_m:
            raise ValueError(
                f"v·dt/substeps = {body.max_speed_mps * dt_s / substeps:.3f} m is not below half the "
                f"body radius "
                f"({body.radius_m} m): the body could pass through thin walls; use a smaller dt_s"
            )
        self.dt_s = dt_s
        self.substeps = substeps
        self._space = pymunk.Space()
        # Chipmunk's default slop (0.1) suits pixels, not metres: allow 2 mm of overlap at most.
        self._space.collision_slop = 0.002
        self._space.iterations = 10
        a, b = workspace.edge_arrays()
        statics = []
        for (ax, ay), (bx, by) in zip(a.tolist(), b.tolist(), strict=True):
            seg = pymunk.Segment(self._space.static_body, (ax, ay), (bx, by), 0.0)
            seg.friction = 0.0
            seg.elasticity = 0.0
            statics.append(seg)
        self._space.add(*statics)
        self._command = (0.0, 0.0)
        self._body = pymunk.Body(1.0, math.inf)
        self._body.velocity_func = self._apply_command
        self._shape = pymunk.Circle(self._body, body.radius_m)
        self._shape.friction = 0.0
        self._shape.elasticity = 0.0
        self._space.add(self._body, self._shape)
        self._body.position = (start_pose[0], start_pose[1])
        self._theta = float(start_pose[2])

    @property
    def pose(self) -> tuple[float, float, float]:
        x, y = self._body.position
        return (x, y, self._theta)

    def step(self, speed_mps: float, turn_rate_radps: float) -> tuple[float, float, float]:
        """Advance one dt with the (already clipped) command; returns the new pose."""
        h = self.dt_s / self.substeps
        body = self._body
        space = self._space
        theta = self._theta
        for _ in range(self.substeps):
            mid = theta + 0.5 * turn_rate_radps * h
            self._command = (speed_mps * math.cos(mid), speed_mps * math.sin(mid))
            space.step(h)
            theta += turn_rate_radps * h
        self._theta = wrap_angle(theta)
        x, y = body.position
        return (x, y, self._theta)

    def _apply_command(self, body: pymunk.Body, gravity: object, damping: float, dt: float) -> None:
        body.velocity = self._command


def body_frame_increment(before: tuple[float, float, float], after: tuple[float, float, float]) -> np.ndarray:
    """(forward, lateral, Δθ) of a move in the frame of the pose before it (what odometry measures)."""
    dx = after[0] - before[0]
    dy = after[1] - before[1]
    c, s = math.cos(before[2]), math.sin(before[2])
    dtheta = wrap_angle(after[2] - before[2])
    return np.array([c * dx + s * dy, -s * dx + c * dy, dtheta])
