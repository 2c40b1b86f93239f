"""Writing a session to Rerun: the entity tree, the per-frame logging, the layout, the session
loop and where its recording goes (viewer, file, web viewer)."""
