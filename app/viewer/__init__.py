"""The browser viewer of a processed building: labelled leaves, storeys, the graph and routes."""
