"""Reading a recording back: its Params, raw Frames and results (``rrd``), read by a child
process that streams the rows (``rows_child``, ``rows_stream``); cutting clips; replaying a
folder of recordings as a regression suite."""
