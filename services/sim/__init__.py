"""MuJoCo hardware stand-in: robot physics at 1 kHz, robot state at 1 kHz, pedestrians.

``core.SimCore`` (no transport, testable in-process), ``service.SimService`` (the bus around it),
``crowd`` / ``crowd_replay`` (social-force scenarios, ETH/UCY replay), ``scenario`` (the shipped
TOML scenarios), ``scene`` (MjSpec composition), ``viz`` (Foxglove SceneUpdate), ``render``
(offscreen video).
"""
