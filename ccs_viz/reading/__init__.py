"""Reading a recording back: its Params, raw Frames and results (``rrd``), vetted first in a
child (``rrd_vet``); cutting clips; replaying a folder of recordings as a regression suite."""
