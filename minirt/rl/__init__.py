"""Training algorithms with pipelined actors: one readable file each."""
