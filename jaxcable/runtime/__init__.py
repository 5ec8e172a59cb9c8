"""What a process needs once, below the physics: the persistent compilation cache and the traced programs
stored beside it."""
