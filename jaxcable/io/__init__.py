"""Files in and out: study files (one reader, the kinds registered in one place), report writers for each
command, atomic writes, and the figures (the only place matplotlib is imported)."""
