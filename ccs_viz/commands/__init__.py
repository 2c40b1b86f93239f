"""One module per ``ccs-viz`` command; each defines a click command and stays thin."""
