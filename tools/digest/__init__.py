"""Episode digest of recorded MCAP logs: are two runs of a deterministic episode identical?"""
