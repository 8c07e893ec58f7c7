"""The runtime layer every service imports: messages, topics, transport, the low-level link,
loop, service lifecycle, health, config, limits, MCAP I/O."""
