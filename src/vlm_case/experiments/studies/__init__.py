"""Studies beyond the paper, each a sweep into the experiment store and a REPORT section."""
