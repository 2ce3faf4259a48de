"""Recording a run (the recorder node and its map gate) and replaying a bag."""
